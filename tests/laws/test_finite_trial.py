"""The paper's update on a finite trial: rho(Q (I - L G)) by the operator and by the matrix.

Condition (29) is about an infinite trial; on a finite one the ends decide
whether the learned input converges (workbench/laws/_lifted.py). Found by a long
run: ``simulate --plant midr:3 --trials 90`` drifts until a command leaves the
plausible range near trial 52 even without noise.
"""

import dataclasses

import numpy as np
import pytest

from workbench.design.pipeline import design
from workbench.laws._lifted import SLOW_RADIUS, finite_trial_radius
from workbench.laws._model import TrialModel


@pytest.fixture(scope="module")
def paper():
    return design(frequencies=2000)


def _dense_radius(d, qfilter, samples):
    G = TrialModel(d.loop, samples).matrix("y")
    eye = np.eye(samples)
    LG = np.column_stack([d.learning_filter.apply(G[:, j]) for j in range(samples)])
    T = np.column_stack([qfilter.apply(col) for col in (eye - LG).T])
    return float(np.max(np.abs(np.linalg.eigvals(T))))


@pytest.mark.parametrize("padding", ["odd", "gust"])
def test_the_operator_radius_is_the_dense_matrix_radius(paper, padding):
    q = dataclasses.replace(paper.problem.qfilter, padding=padding)
    assert finite_trial_radius(paper.loop, q, paper.learning_filter, 600) == pytest.approx(
        _dense_radius(paper, q, 600), abs=1e-9
    )


def test_the_default_odd_padding_keeps_a_mode_at_one_and_gust_padding_converges(paper):
    q = paper.problem.qfilter
    assert q.padding == "odd"
    odd = finite_trial_radius(paper.loop, q, paper.learning_filter, 1200)
    gust = finite_trial_radius(
        paper.loop, dataclasses.replace(q, padding="gust"), paper.learning_filter, 1200
    )
    assert SLOW_RADIUS < odd <= 1.0 + 1e-9  # v(0) learns without feedback: no decay
    assert gust < 0.97  # the same design on the same trial, Gustafsson's ends
