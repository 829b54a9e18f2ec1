"""The star count law of §3.2: N(< m) = a·10^(b m) (Eq. 3.1–3.2) fitted on a catalogue, and
Table 3.1 (the worst-case fraction of candidates a magnitude filter keeps, Eq. 3.2)."""

from __future__ import annotations

import numpy as np

TABLE_3_1_TOLERANCES = (0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0)  # tol_mag of Table 3.1 [mag]


def star_count_fit(magnitudes: np.ndarray, m_min: float, m_max: float) -> tuple[float, float]:
    """(a, b) of N(< m) = a · 10^(b m), Eq. (3.1), least squares in log10 N.

    Every star with m_min ≤ m ≤ m_max is one point (m, log10 N(≤ m)), N counted over the whole
    list: the sorted-catalogue curve of Fig. 3.1. NaN magnitudes are ignored.
    """
    m = np.sort(np.asarray(magnitudes, dtype=np.float64))
    m = m[np.isfinite(m)]
    count = np.searchsorted(m, m, side="right")
    use = (m >= m_min) & (m <= m_max)
    if np.count_nonzero(use) < 2:
        raise ValueError(f"fewer than 2 stars between {m_min} and {m_max}")
    b, log_a = np.polyfit(m[use], np.log10(count[use]), 1)
    return float(10.0**log_a), float(b)


def table_3_1(b: float, tolerances: tuple[float, ...] = TABLE_3_1_TOLERANCES) -> np.ndarray:
    """Worst-case fraction of candidate stars kept by a ±tol_mag magnitude filter, Eq. (3.2):
    N_mf,wc / N = 1 − 10^(−2 b tol_mag), as tabulated in Table 3.1.

    The worst case is an observed magnitude m_max − tol_mag, whose window [m_max − 2 tol_mag,
    m_max] keeps N(m_max) − N(m_max − 2 tol_mag) of the N(m_max) stars under Eq. (3.1); the
    factor a cancels, so only the slope b enters.
    """
    return 1.0 - 10.0 ** (-2.0 * b * np.asarray(tolerances, dtype=np.float64))
