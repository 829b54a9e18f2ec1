"""catalog_bound and fov_bound refuse bad arguments and tables without usable stars instead of
returning inf or a silently different answer."""

import numpy as np
import pytest

import bound
from startrack_jax.errors import UsageError

from .test_catalogs import _table


@pytest.fixture(scope="module")
def table():
    return _table(40)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_brightest=-1), "n_brightest"),
        (dict(n_brightest=0), "n_brightest"),
        (dict(n_brightest=True), "n_brightest"),
        (dict(diameter=-0.1), "diameter"),
        (dict(diameter=0.0), "diameter"),
        (dict(diameter=np.nan), "diameter"),
        (dict(exposure=np.inf), "exposure"),
        (dict(t_min=0.0), "t_min"),
        (dict(t_min=9000.0, t_max=5000.0), "below t_max"),
    ],
)
def test_catalog_bound_refuses_bad_arguments(table, kwargs, match):
    with pytest.raises(UsageError, match=match):
        bound.catalog_bound(table, **kwargs)


@pytest.mark.parametrize("kwargs", [dict(n_brightest=2.5), dict(exposure="1")])
def test_catalog_bound_refuses_wrong_types(table, kwargs):
    # the host check says UsageError; with jaxtyping/beartype checking on (this test suite),
    # the annotation refuses the type first: a TypeError. Either way, no answer comes back.
    with pytest.raises((UsageError, TypeError), match="n_brightest|exposure"):
        bound.catalog_bound(table, **kwargs)


def test_catalog_bound_refuses_empty_and_unusable_tables(table):
    with pytest.raises(UsageError, match="empty"):
        bound.catalog_bound(table.select(np.zeros(len(table), bool)))
    no_colour = table.select(np.arange(len(table)))
    no_colour.colours[("B", "V")][:] = np.nan
    with pytest.raises(UsageError, match="0 of 40 stars usable"):
        bound.catalog_bound(no_colour)
    one = table.select(np.array([0]))
    with pytest.raises(UsageError, match="1 of 1 stars usable"):
        bound.catalog_bound(one)


def test_catalog_bound_accepts_numpy_integers(table):
    a = bound.catalog_bound(table, n_brightest=np.int64(10), diameter=0.05, exposure=0.2)
    b = bound.catalog_bound(table, n_brightest=10, diameter=0.05, exposure=0.2)
    assert a == b and np.isfinite(a)


def _fov_inputs(n=30):
    rng = np.random.default_rng(1)
    r = rng.normal(size=(n, 3))
    return r / np.linalg.norm(r, axis=1, keepdims=True), np.ones(n)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fov=-0.1), "fov"),
        (dict(fov=0.0), "fov"),
        (dict(fov=np.nan), "fov"),
        (dict(fov=20.0), "degrees"),
        (dict(dec=np.deg2rad(100.0)), "dec"),
        (dict(ra=np.nan), "ra"),
        (dict(roll=np.inf), "roll"),
        (dict(chunk=0), "chunk"),
    ],
)
def test_fov_bound_refuses_bad_arguments(kwargs, match):
    r, f = _fov_inputs()
    args = dict(ra=0.0, dec=0.0, fov=np.deg2rad(40.0)) | kwargs
    pointing = (args.pop("ra"), args.pop("dec"))
    with pytest.raises(UsageError, match=match):
        bound.fov_bound(r, f, pointing, **args)


def test_fov_bound_old_degree_signature_fails_loudly():
    # fov_bound(r, f, ra, dec, fov_deg) mixed radians and degrees; the old call is an error now
    r, f = _fov_inputs()
    with pytest.raises(TypeError):
        bound.fov_bound(r, f, 0.0, 0.0, 40.0)
    with pytest.raises(TypeError):
        bound.fov_bound(r, f, ra=0.0, dec=0.0, fov_deg=40.0)


def test_fov_bound_refuses_bad_star_arrays():
    r, f = _fov_inputs()
    fov = np.deg2rad(40.0)
    with pytest.raises(UsageError, match="fisher must be >= 0"):
        bound.fov_bound(r, -f, (0.0, 0.0), fov=fov)
    # a wrong shape: UsageError from the host check, or TypeError from jaxtyping when checked
    with pytest.raises((UsageError, TypeError), match="unit_vectors"):
        bound.fov_bound(r[:, :2], f, (0.0, 0.0), fov=fov)
    bad = r.copy()
    bad[3, 0] = np.nan
    with pytest.raises(UsageError, match="unit_vectors"):
        bound.fov_bound(bad, f, (0.0, 0.0), fov=fov)
