"""x64 is switched on by importing the packages and checked at call time; jaxtyping checks on."""

import jax
import numpy as np
import pytest

import bound
import photometry as ph
from tests.typecheck import is_checked


def test_importing_turned_x64_on():
    assert jax.numpy.asarray(1.0).dtype == np.float64


def test_turning_x64_off_afterwards_is_a_clear_error():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match="jax_enable_x64"):
            ph.blackbody_magnitudes(5000.0, ("V",))
        with pytest.raises(RuntimeError, match="jax_enable_x64"):
            bound.centroid_fisher(5000.0, 1e-9, 0.05, 0.2)
    finally:
        jax.config.update("jax_enable_x64", True)
    assert np.isfinite(ph.blackbody_magnitudes(5000.0, ("V",))).all()


def test_annotations_are_checked_in_this_suite():
    if not is_checked(ph.spectral_exitance):
        pytest.skip("photometry was imported before tests/conftest.py ran")
    assert is_checked(bound.attitude_fisher)
    from startrack_jax import observe

    assert is_checked(observe.simulate)
    with pytest.raises(TypeError, match="unit_vectors"):
        bound.attitude_fisher(np.ones((4, 2)), np.ones(4))  # "n 3" is checked
