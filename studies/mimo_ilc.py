"""Study: MIMO ILC of all four segments against four decentralised SISO designs.

Writes into ``--out`` (default ``studies/out/mimo_ilc`` beside this file) the MIMO
section (:func:`workbench.report.section.channel_section`): the 4x4 model table for
M = 1-12 (states, transmission zeros, RHP zeros), design (iii) with the cvxpy SDP
and the CasADi NLP certified on a dense grid, the decentralised baseline on the
coupled plant side by side, ten trials on the PDE with noise on every sensor, and
``note.md`` (the closing note) with figures. Progress: a line per step on stderr,
with the time since the start. ``--quick`` is a reduced size (one tap, a
48-point grid, three trials of 300 samples); the test suite runs the full size.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.runner.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

from workbench.report.section import SectionSettings, channel_section  # noqa: E402

#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "mimo_ilc"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--plant", default="pde")
    parser.add_argument(
        "--taps",
        type=int,
        default=SectionSettings.taps,
        help=f"forward taps of every entry of L (default {SectionSettings.taps})",
    )
    parser.add_argument("--quick", action="store_true", help="reduced size")
    args = parser.parse_args(argv)
    if args.quick:
        st = SectionSettings(
            taps=1, grid=48, frequencies=1000, orders=(1, 3), trials=3, samples=300
        )
    else:
        st = SectionSettings(taps=args.taps)
    STEPS(f"mimo_ilc: {st.taps} taps, orders {st.orders[0]}-{st.orders[-1]}, {st.trials} trials")
    n = channel_section(args.out, plant=args.plant, settings=st, progress=STEPS)
    STEPS(f"figures, mimo.json and note.md in {args.out}")
    print((Path(args.out) / "note.md").read_text())
    return 0 if n["designs"]["cvxpy"]["hinf_dense"] < 1 else 1


if __name__ == "__main__":
    sys.exit(main())
