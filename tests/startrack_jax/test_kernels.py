"""PS / EPS kernel generators and their metrics (thesis §5.3.2, Figs 5.8–5.9, Tables 5.1–5.2)."""

from itertools import combinations
from math import comb

import numpy as np
import pytest

from startrack_jax.starid.kernels import (
    expected_time_to_discovery,
    kernel_sequence,
    worst_case_failure_count_sum,
)

# Thesis Table 5.1 (expected time to discovery for triads; source Arnas, Fialho & Mortari 2017):
# n: (PS, EPS), values as printed (2 decimals).
TABLE_5_1 = {
    3: (1.00, 1.00),
    4: (2.20, 2.20),
    5: (4.19, 4.19),
    6: (6.86, 6.74),
    7: (9.89, 9.74),
    8: (13.01, 12.85),
    9: (15.91, 15.62),
    10: (18.37, 18.03),
    11: (20.26, 19.91),
    12: (21.55, 21.04),
    13: (22.28, 21.72),
    14: (22.54, 21.98),
    15: (22.42, 21.67),
    16: (22.04, 21.24),
    17: (21.48, 20.68),
    18: (20.81, 19.80),
    19: (20.10, 19.05),
    20: (19.38, 18.33),
}

# Thesis Table 5.2 (worst-case failure count sum for triads; source Arnas, Fialho & Mortari 2017).
TABLE_5_2 = {
    3: (0, 0),
    4: (3, 3),
    5: (12, 12),
    6: (34, 32),
    7: (66, 65),
    8: (128, 123),
    9: (198, 192),
    10: (321, 311),
    11: (464, 454),
    12: (670, 660),
    13: (878, 867),
    14: (1239, 1219),
    15: (1564, 1546),
    16: (1999, 1975),
    17: (2520, 2494),
    18: (3192, 3156),
    19: (3781, 3755),
    20: (4695, 4642),
}


def _fig_5_8(n):
    """Literal transcription of Fig. 5.8 (PS), 1-based."""
    out = []
    for dj in range(1, n - 2 + 1):
        for dk in range(1, n - dj - 1 + 1):
            for i in range(1, n - dj - dk + 1):
                out.append((i, i + dj, i + dj + dk))
    return out


def _fig_5_9(n):
    """Literal transcription of Fig. 5.9 (EPS), 1-based."""
    out = []
    for dj in range(1, n - 2 + 1):
        for dk in range(1, n - dj - 1 + 1):
            for ii in range(1, 3 + 1):
                for i in range(ii, n - dj - dk + 1, 3):
                    out.append((i, i + dj, i + dj + dk))
    return out


def _one_based(kind, n, kappa=3):
    return [tuple(int(x) + 1 for x in row) for row in kernel_sequence(kind, n, kappa)]


@pytest.mark.parametrize("n", sorted(TABLE_5_1))
def test_table_5_1_expected_time_to_discovery(n):
    ps, eps = TABLE_5_1[n]
    assert round(expected_time_to_discovery("PS", n), 2) == pytest.approx(ps, abs=1e-9)
    assert round(expected_time_to_discovery("EPS", n), 2) == pytest.approx(eps, abs=1e-9)


@pytest.mark.parametrize("n", sorted(TABLE_5_2))
def test_table_5_2_worst_case_failure_count_sum(n):
    ps, eps = TABLE_5_2[n]
    assert worst_case_failure_count_sum("PS", n) == ps
    assert worst_case_failure_count_sum("EPS", n) == eps


def test_small_n_by_hand():
    # n = 4, PS: 123, 234, 124, 134; scenes: all true (1), or one spike (4 scenes).
    assert expected_time_to_discovery("PS", 4) == pytest.approx((1 + 1 + 2 + 3 + 4) / 5)
    assert expected_time_to_discovery("PS", 3) == 1.0
    assert worst_case_failure_count_sum("PS", 3) == 0


@pytest.mark.parametrize("kind", ["PS", "EPS"])
@pytest.mark.parametrize("kappa", [2, 3, 4, 5])
@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 5, 6, 7, 9, 12])
def test_every_kernel_exactly_once(kind, kappa, n):
    seq = kernel_sequence(kind, n, kappa)
    assert seq.shape == (comb(n, kappa) if n >= kappa else 0, kappa)
    assert seq.dtype.kind == "i"
    rows = [tuple(int(x) for x in r) for r in seq]
    assert len(set(rows)) == len(rows)
    assert sorted(rows) == list(combinations(range(n), kappa))


def test_ps_n4_n5_explicit():
    # Fig. 5.8 loops written out by hand (1-based).
    assert _one_based("PS", 4) == [(1, 2, 3), (2, 3, 4), (1, 2, 4), (1, 3, 4)]
    assert _one_based("PS", 5) == [
        (1, 2, 3),
        (2, 3, 4),
        (3, 4, 5),  # dj=1, dk=1
        (1, 2, 4),
        (2, 3, 5),  # dj=1, dk=2
        (1, 2, 5),  # dj=1, dk=3
        (1, 3, 4),
        (2, 4, 5),  # dj=2, dk=1
        (1, 3, 5),  # dj=2, dk=2
        (1, 4, 5),  # dj=3, dk=1
    ]


@pytest.mark.parametrize("n", range(0, 21))
def test_triads_match_figure_listings(n):
    assert _one_based("PS", n) == _fig_5_8(n)
    assert _one_based("EPS", n) == _fig_5_9(n)


def test_eps_first_kernels():
    # §5.3.2 text, n = 6: PS 1-2-3, 2-3-4, 3-4-5, 4-5-6, 1-2-4, ...;
    # EPS 1-2-3, 4-5-6, 2-3-4, 3-4-5, 1-2-4, ...
    assert _one_based("PS", 6)[:5] == [(1, 2, 3), (2, 3, 4), (3, 4, 5), (4, 5, 6), (1, 2, 4)]
    assert _one_based("EPS", 6)[:5] == [(1, 2, 3), (4, 5, 6), (2, 3, 4), (3, 4, 5), (1, 2, 4)]
    # n = 9: the three interleaved passes over i for dj = dk = 1
    assert _one_based("EPS", 9)[:7] == [
        (1, 2, 3),
        (4, 5, 6),
        (7, 8, 9),
        (2, 3, 4),
        (5, 6, 7),
        (3, 4, 5),
        (6, 7, 8),
    ]
    # n <= 5: EPS coincides with PS (at most 3 shifts per gap pair)
    for n in range(3, 6):
        assert _one_based("EPS", n) == _one_based("PS", n)


def test_kappa_2_and_4_sequences():
    assert _one_based("PS", 4, 2) == [(1, 2), (2, 3), (3, 4), (1, 3), (2, 4), (1, 4)]
    assert _one_based("EPS", 4, 2) == [(1, 2), (3, 4), (2, 3), (1, 3), (2, 4), (1, 4)]
    assert _one_based("PS", 6, 4)[:4] == [(1, 2, 3, 4), (2, 3, 4, 5), (3, 4, 5, 6), (1, 2, 3, 5)]
    assert _one_based("EPS", 8, 4)[:5] == [
        (1, 2, 3, 4),
        (5, 6, 7, 8),
        (2, 3, 4, 5),
        (3, 4, 5, 6),
        (4, 5, 6, 7),
    ]
    for kind in ("PS", "EPS"):
        for kappa in (2, 4):
            for n in range(kappa, 11):
                seq = kernel_sequence(kind, n, kappa)
                assert sorted(map(tuple, seq.tolist())) == list(combinations(range(n), kappa))
                assert np.all(np.diff(seq, axis=1) > 0)


def test_metrics_other_kappa_consistent():
    # n = κ: a single kernel; one spike -> no good kernel, so only the all-true scene counts.
    for kappa in (2, 4):
        for kind in ("PS", "EPS"):
            assert expected_time_to_discovery(kind, kappa, kappa) == 1.0
            assert worst_case_failure_count_sum(kind, kappa, kappa) == 0
            # one spike among κ + 1 stars: worst case is the last kernel tried
            assert worst_case_failure_count_sum(kind, kappa + 1, kappa) == kappa


def test_validation():
    assert kernel_sequence("PS", 2).shape == (0, 3)
    assert kernel_sequence("EPS", 0, 4).shape == (0, 4)
    with pytest.raises(ValueError):
        kernel_sequence("PS", 5, 1)
    with pytest.raises(ValueError):
        kernel_sequence("XYZ", 5)
    with pytest.raises(TypeError):
        kernel_sequence("PS", 5.0)
    with pytest.raises(ValueError):
        expected_time_to_discovery("PS", 2)
    assert worst_case_failure_count_sum("EPS", 2) == 0
    with pytest.raises(ValueError):
        worst_case_failure_count_sum("PS", 30)
