"""blackbody_magnitudes / system_magnitudes check concrete temperatures on the host: a clear
ValueError, not an XLA callback error buried in a long traceback."""

import jax
import numpy as np
import pytest

import photometry as ph
from photometry.synthetic import check_temperature


@pytest.mark.parametrize("t", [0.0, -5.0, np.nan, np.inf, [5000.0, 0.0], np.array([[1e4, -1]])])
def test_bad_temperature_is_a_value_error(t):
    with pytest.raises(ValueError, match="temperature must be finite and > 0 K") as err:
        ph.blackbody_magnitudes(t, ("B", "V"))
    assert not isinstance(err.value, jax.errors.JaxRuntimeError)  # raised before XLA runs
    with pytest.raises(ValueError, match="temperature must be finite"):
        ph.system_magnitudes(ph.photometric_system(("V",)), t)


def test_text_temperature_is_a_value_error():
    with pytest.raises(ValueError, match="must be a number"):
        check_temperature("hot")
    # through the public function: the same ValueError, or a TypeError from jaxtyping's
    # annotation check when it is on (as in this test suite)
    with pytest.raises((ValueError, TypeError)):
        ph.blackbody_magnitudes("hot", ("V",))


def test_good_and_traced_temperatures_still_work():
    m = ph.blackbody_magnitudes(np.array([4000.0, 9000.0]), ("B", "V"))
    assert m.shape == (2, 2) and np.isfinite(m).all()
    jitted = jax.jit(lambda t: ph.blackbody_magnitudes(t, ("B", "V")))
    np.testing.assert_allclose(jitted(np.array([4000.0, 9000.0])), m, rtol=1e-12)
