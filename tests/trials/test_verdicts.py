"""The verdict of each row of the paper-vs-run table, on values chosen to agree or not."""

from workbench.reproduce import verdicts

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
    "pwy_at_cutoff": 0.0244,
    "hinf_i": {"cvxpy": 0.0764182, "casadi": 0.0764182},
    "hinf_ii": {"cvxpy": 0.869427, "casadi": 0.869427},
    "hinf_iii": {"cvxpy": 0.931301, "casadi": 0.931301},
    "max_L_ii": {"cvxpy": 20.0000001, "casadi": 19.9999},
    "max_L_iii": {"cvxpy": 20.0, "casadi": 20.0},
    "trials_iii": 1,
}
CERTS = {
    "i": {"cvxpy": (0.0764181, 0.0765422), "casadi": (0.0764180, 0.0765422)},
    "ii": {"cvxpy": (0.8694271, 0.8694601), "casadi": (0.8694270, 0.8694601)},
    "iii": {"cvxpy": (0.9313014, 0.9314569), "casadi": (0.931301, 0.9314569)},
}


def test_verdicts_of_the_papers_numbers():
    v = verdicts(RUN, CERTS)
    for key in ("full_states", "minimal_states", "cancelled", "zeros", "closed_loop_states"):
        assert v[key].startswith("agrees"), key
    assert v["rhp_zero"].startswith("agrees") and v["N"].startswith("agrees")
    assert v["pwy_at_cutoff"].startswith("agrees within the paper's reading")
    assert v["hinf_ii"].startswith("agrees") and "0.8695 over all frequencies" in v["hinf_ii"]
    assert v["hinf_iii"].startswith("agrees")
    # design (i): better than the paper's 0.093, with the certificate and the exact value
    assert v["hinf_i"].startswith("improves on the paper: 0.0764 against the paper's 0.093")
    assert "certified lower bound 0.0764" in v["hinf_i"]
    assert "0.0765 over all frequencies" in v["hinf_i"]
    assert v["max_L_ii"].startswith("agrees") and v["max_L_iii"].startswith("agrees")
    # trials to 0.1 K: the paper's 3 is the rig experiment
    assert v["trials_iii"].startswith("differs") and "rig experiment" in v["trials_iii"]


def test_verdicts_that_differ():
    run = dict(RUN, minimal_states=11, N=4.9, hinf_ii={"cvxpy": 0.95, "casadi": 0.95})
    run["max_L_iii"] = {"cvxpy": 20.5, "casadi": 20.0}
    run["pwy_at_cutoff"] = 0.06
    v = verdicts(run, CERTS)
    assert v["minimal_states"] == "differs: 11 against 10"
    assert v["N"].startswith("differs") and v["hinf_ii"].startswith("differs")
    assert v["max_L_iii"].startswith("differs") and "breaks the bound" in v["max_L_iii"]
    assert v["pwy_at_cutoff"].startswith("differs")
    assert verdicts(dict(RUN, trials_iii=None), CERTS)["trials_iii"].startswith("differs")
