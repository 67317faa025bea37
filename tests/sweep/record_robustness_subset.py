"""Record the design and margin of 40 tasks of the robustness study as a given commit gives them.

``python tests/sweep/record_robustness_subset.py COMMIT`` runs :data:`SUBSET_SPEC`
(the first 20 rods of ``studies/robustness.toml``, both designs, design and margin:
the study's own tasks, with its 100,000-frequency margin) through ``workbench sweep``
with 2 workers, with the workbench that is importable (check out ``COMMIT`` and put it
first on ``PYTHONPATH``), and writes every deterministic output of ``results.nc`` to
``robustness_subset.json`` beside this file, floats as Python writes them (their
``repr``, which reads back to the same bits), with the commit they came from.

``tests/sweep/test_robustness_subset.py`` checks that the code of today gives the same
bits. Not a test itself (pytest collects ``test_*.py`` only).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

#: The subset of studies/robustness.toml: its [grid], [fixed] and [random] draws (the first 20
#: samples of the same seeded generators: a uniform draw does not depend on how many follow),
#: design and margin only.
SUBSET_SPEC = """
[study]
name = "robustness_subset"
compute = ["design", "margin"]

[fixed]
order = 3
plant = "pde"      # the study's trial settings (not computed here), so that every
trials = 10        # parameter of a task is the study's own
noise = 0.1
seed = 1

[grid]
method = ["hinf-bounded", "proposed"]

[random]
samples = 20
seed = 20261215
truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }
truth_conductivity = { dist = "uniform", low = "80 %", high = "120 %" }
truth_specific_heat = { dist = "uniform", low = "80 %", high = "120 %" }
truth_density = { dist = "uniform", low = "80 %", high = "120 %" }
"""

DATA = Path(__file__).with_name("robustness_subset.json")


def values(ds) -> dict[str, list]:  # noqa: ANN001 - an xarray.Dataset
    """Every deterministic output of ``ds`` (no wall times), as nested lists."""
    from workbench.sweep.outputs import OUTPUTS

    out = {}
    for name in ds.data_vars:
        o = OUTPUTS.get(name)
        if o is None or not o.deterministic:
            continue
        v = ds[name].values
        out[name] = v.astype(float).tolist() if v.dtype.kind == "f" else v.tolist()
    return out


def main(argv: list[str]) -> int:
    import xarray as xr

    from workbench.sweep import parse_spec, run_study

    commit = argv[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "subset"
        study = parse_spec(SUBSET_SPEC, "subset.toml")
        outcome, _ = run_study(study, out, workers=2, progress=None)
        assert outcome.failed == 0 and outcome.computed == 40, outcome
        with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
            ds = ds.load()
    doc = {
        "commit": commit,
        "what": "deterministic outputs of results.nc for SUBSET_SPEC (record_robustness_subset.py)",
        "dims": list(ds["margin"].dims),
        "method": [str(m) for m in ds["method"].values],
        "values": values(ds),
    }
    head = {k: v for k, v in doc.items() if k != "values"}
    lines = [json.dumps(head)[:-1] + ', "values": {']
    lines += [
        f"{json.dumps(name)}: {json.dumps(v, allow_nan=True)}," for name, v in doc["values"].items()
    ]
    lines[-1] = lines[-1].rstrip(",")
    DATA.write_text("\n".join(lines) + "\n}}\n")  # one output a line
    margin = np.asarray(doc["values"]["margin"])
    print(f"wrote {DATA}: margins {margin.min():.6f} .. {margin.max():.6f} from {commit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
