"""The verdict of each row of the paper-vs-run table, on values chosen to agree or not."""

import pytest

from workbench.reproduce import verdicts
from workbench.verdicts import RULES, below_from, format_value, tolerance

#: A run whose values are those of the paper's Sec. III and V (typed in from the paper).
RUN = {
    "full_states": 13,
    "minimal_states": 10,
    "cancelled": 3,
    "zeros": {"count": 9, "values": []},
    "rhp_zero": [0.10112],
    "relative_degree": 1,
    "N": 4.85752,
    "closed_loop_states": 21,
    "pwy_at_cutoff": 0.0268,
    "hinf_i": {"cvxpy": 0.0764182, "casadi": 0.0764182},
    "hinf_ii": {"cvxpy": 0.869427, "casadi": 0.869427},
    "hinf_iii": {"cvxpy": 0.931301, "casadi": 0.931301},
    "max_L_ii": {"cvxpy": 20.0000001, "casadi": 19.9999},
    "max_L_iii": {"cvxpy": 20.0, "casadi": 20.0},
    "trials_iii": 3,
}
CERTS = {
    "i": {"cvxpy": (0.0764181, 0.0765422), "casadi": (0.0764180, 0.0765422)},
    "ii": {"cvxpy": (0.8694271, 0.8694601), "casadi": (0.8694270, 0.8694601)},
    "iii": {"cvxpy": (0.9313014, 0.9314569), "casadi": (0.931301, 0.9314569)},
}
#: The measured RMS of this repository's default run (pde, 0.1 K noise, seed 1), design (iii).
MEASURED = [1.14, 0.364, 0.192, 0.142, 0.278, 0.176, 0.141, 0.128, 0.117, 0.1114]
TRIALS = {"measured": MEASURED, "threshold": 0.1, "noise": 0.1, "plant": "pde", "simulated": True}


@pytest.mark.parametrize(
    ("paper", "tol"), [(4.8575, 5e-5), (0.1011, 5e-5), (0.869, 5e-4), (0.03, 5e-3), (20.0, 0.5)]
)
def test_the_tolerance_is_half_the_papers_last_digit(paper, tol):
    assert tolerance(paper) == pytest.approx(tol, rel=1e-12)


def test_verdicts_of_the_papers_numbers():
    v = verdicts(RUN, CERTS, grid=1000)
    for key in ("full_states", "minimal_states", "cancelled", "zeros", "closed_loop_states"):
        assert v[key].startswith("agrees"), key
    assert v["rhp_zero"] == "agrees: 0.10112 against 0.1011, within +-5e-05"
    # the verdict shows N as its column does (5 digits), not more coarsely
    assert v["N"] == f"agrees: {format_value(4.85752)} against 4.8575, within +-5e-05"
    assert v["pwy_at_cutoff"].startswith("agrees: 0.0268 against ~0.03")
    assert v["hinf_ii"].startswith("agrees: 0.86943 against 0.869, within +-0.0005")
    assert "this L over all frequencies (exact, not a grid): 0.86946" in v["hinf_ii"]
    assert v["hinf_iii"].startswith("agrees")
    # design (i): better than the paper's 0.093; what is certified is the grid bracket and
    # the exact norm of this L, never "a lower bound over all frequencies"
    assert v["hinf_i"].startswith("improves on the paper: 0.076418 against the paper's 0.093")
    assert "the optimum on the 1000-point design grid lies in [0.076418, 0.076418]" in v["hinf_i"]
    assert "over all frequencies (exact, not a grid): 0.076542" in v["hinf_i"]
    assert "lower bound" not in v["hinf_i"]
    assert v["max_L_ii"].startswith("agrees") and v["max_L_iii"].startswith("agrees")
    assert v["trials_iii"].startswith("agrees")


def test_pwy_19_percent_off_differs():
    """|P_wy| at the cutoff: 0.0244 against "approximately 0.03" is off by 0.0056 > 0.005."""
    v = verdicts(dict(RUN, pwy_at_cutoff=0.024443), CERTS)
    assert v["pwy_at_cutoff"].startswith("differs: 0.024443 against ~0.03")
    assert "19 %" in v["pwy_at_cutoff"] and "+-0.005" in v["pwy_at_cutoff"]


def test_trials_compare_the_measured_rms_with_the_papers_measurement():
    """This run's measured RMS never falls below 0.1 K: that is what is said, not the true 4."""
    v = verdicts(dict(RUN, trials_iii=None), CERTS, trials=TRIALS)["trials_iii"]
    assert v.startswith("differs: this run's measured RMS (simulated plant pde, sensor noise")
    assert "stays above 0.1 K in all 10 trials (lowest 0.1114 K, trial 10)" in v
    assert "the paper's rig reached it in trial 3" in v
    v = verdicts(dict(RUN, trials_iii=4), CERTS, trials=TRIALS)["trials_iii"]
    assert v.startswith("differs") and "in trial 4, the paper's rig in 3" in v


def test_verdicts_that_differ():
    run = dict(RUN, minimal_states=11, N=4.9, hinf_ii={"cvxpy": 0.95, "casadi": 0.95})
    run["max_L_iii"] = {"cvxpy": 20.5, "casadi": 20.0}
    run["pwy_at_cutoff"] = 0.06
    v = verdicts(run, CERTS)
    assert v["minimal_states"] == "differs: 11 against 10"
    assert v["N"].startswith("differs: 4.9 against 4.8575") and v["hinf_ii"].startswith("differs")
    assert v["max_L_iii"].startswith("differs") and "breaks the bound" in v["max_L_iii"]
    assert v["pwy_at_cutoff"].startswith("differs")


def test_the_rules_are_stated_with_their_tolerances():
    text = " ".join(f"{a}: {b}" for a, b in RULES)
    for tol in ("+- 0.00005", "+- 0.0005", "+- 0.005", "1e-6 relative"):
        assert tol in text
    assert "measured RMS" in text and "true RMS" in text


def test_below_from_says_where_the_series_is_below():
    rms = [1.1, 0.35, 0.16, 0.099, 0.26, 0.14, 0.095, 0.075, 0.062, 0.053]
    assert below_from(rms, 0.1) == (
        "first below in trial 4; above again in trials 5-6; below from trial 7 on"
    )
    assert below_from([0.3, 0.2], 0.1) == "never below"
