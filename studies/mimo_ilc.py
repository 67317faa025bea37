"""Study: MIMO ILC of all four segments against four decentralised SISO designs.

Writes into ``--out`` (default ``studies_out/mimo``) the MIMO section
(:func:`workbench.mimo.section.mimo_section`): the 4x4 model table for M = 1-12
(states, transmission zeros, RHP zeros), design (iii) with the cvxpy SDP and the
CasADi NLP certified on a dense grid, the decentralised baseline on the coupled
plant side by side, ten trials on the PDE with noise on every sensor, and
``note.md`` (the closing note) with figures. ``--quick`` is the reduced size the
tests run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.mimo.section import SectionSettings, mimo_section


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="studies_out/mimo")
    parser.add_argument("--plant", default="pde")
    parser.add_argument(
        "--taps",
        type=int,
        default=SectionSettings.taps,
        help=f"forward taps of every entry of L (default {SectionSettings.taps})",
    )
    parser.add_argument("--quick", action="store_true", help="reduced size (tests)")
    args = parser.parse_args(argv)
    if args.quick:
        st = SectionSettings(
            taps=1, grid=48, frequencies=1000, orders=(1, 3), trials=3, samples=300
        )
    else:
        st = SectionSettings(taps=args.taps)
    n = mimo_section(
        Path(args.out), plant=args.plant, settings=st, progress=lambda m: print(m, file=sys.stderr)
    )
    print((Path(args.out) / "note.md").read_text())
    return 0 if n["designs"]["cvxpy"]["hinf_dense"] < 1 else 1


if __name__ == "__main__":
    sys.exit(main())
