"""colour-science as an independent implementation of Planck's law (photometry/planck.py).

colour's ``planck_law`` returns spectral radiance with its own (rounded) radiation constants;
given the exact CODATA 2018 c1 = 2πhc² and c2 = hc/k it must equal our exitance / π to float
rounding. Both evaluate 1/expm1(x), x = c2/(λT); a relative rounding δ of x changes the result
by ≈ x·δ, so the tolerance is 16 ε (1 + x_max): a few ulps of each product, amplified by x.
"""

import numpy as np
import pytest

import photometry as ph
from photometry.constants import BOLTZMANN, PLANCK, SPEED_OF_LIGHT

colour = pytest.importorskip("colour")


def test_spectral_exitance_matches_colour_planck_law():
    wl = np.linspace(200e-9, 2500e-9, 47)
    t = np.array([2000.0, 3500.0, 5772.0, 12000.0, 30000.0])
    c1 = 2 * np.pi * PLANCK * SPEED_OF_LIGHT**2
    c2 = PLANCK * SPEED_OF_LIGHT / BOLTZMANN
    theirs = np.pi * colour.colorimetry.planck_law(wl, t, c1=c1, c2=c2)  # shape (n_wl, n_t)
    ours = np.asarray(ph.spectral_exitance(wl[:, None], t[None, :]))
    x_max = c2 / (wl.min() * t.min())
    np.testing.assert_allclose(ours, theirs, rtol=16 * np.finfo(float).eps * (1 + x_max))
