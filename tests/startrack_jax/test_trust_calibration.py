"""The false-match probability is not optimistic on 1e5 hostile scenes (issue 11's quick-mode
calibration): on thesis scenes with 2 and with 20 false stars per scene (the issue's range;
there the calibration without the position check found gross answers with P ≤ 1e-12), the
wrong answers (attitude error > 1°) with P ≤ α stay, in every decade α, within the binomial
bound of N α. The bound is the 1 − 1e-4 quantile per decade and set (24 checks: a P that
keeps its promise fails one with probability ≤ 0.24 %); the identifier is the calibration's
(v03, the mirror test, the position check, the confusable stars withheld; ``runners.trust``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from startrack_jax.presets import thesis_setup
from startrack_jax.runners import trust

N = 50_000  # scenes per set: 1e5 in all


@pytest.fixture(scope="module")
def calibration():
    params = trust.FalseMatchCalibration(
        position_check=True, withhold_confusable=True, more_false_star_rates=(2.0, 20.0)
    )
    base = trust._base(params)
    setup = thesis_setup("magnitude", base)
    return setup, base, trust._scene_sets(setup, params, 5)


@pytest.mark.spread
@pytest.mark.parametrize("name", ["false stars 2", "false stars 20"])
def test_wrong_answers_with_p_below_alpha_stay_within_the_binomial_bound(calibration, name):
    setup, base, sets = calibration
    scenes, truth = sets[name](0, N)
    prob, gross, _, identified = trust._chunk_outcomes(setup, base, scenes, truth)
    assert identified.mean() > 0.5  # the scenes are mostly identifiable: wrong ones are rare
    wrong = prob[gross]
    for alpha in trust.DECADES:
        bound = stats.binom.ppf(1 - 1e-4, N, alpha)
        assert np.sum(wrong <= alpha) <= bound, (name, alpha, np.sort(wrong)[:5])
