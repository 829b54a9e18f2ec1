"""StarTable ↔ astropy Table / pandas: units on the columns, clear errors for what is missing.

Round trips convert rad → deg/mas and back: one multiplication each way by astropy's scale, so
rtol = 4 ε.
"""

import astropy.units as u
import numpy as np
import pytest
from astropy.table import MaskedColumn, QTable, Table
from astropy.time import Time

from startrack_jax.catalog import StarTable

RTOL = 4 * np.finfo(float).eps


def _stars(n=6):
    rng = np.random.default_rng(3)
    return StarTable(
        catalog="test",
        ids=np.arange(10, 10 + n),
        ra=rng.uniform(0, 2 * np.pi, n),
        dec=rng.uniform(-1.5, 1.5, n),
        epoch=2016.0,
        pm_ra=rng.normal(size=n) * 1e-8,
        pm_dec=rng.normal(size=n) * 1e-8,
        parallax=np.full(n, np.nan),
        magnitudes={"V": rng.uniform(0, 9, n)},
        magnitude_errors={"V": np.full(n, 0.01)},
        colours={("B", "V"): rng.uniform(-0.3, 2, n)},
        flags={"multiple": rng.random(n) > 0.5},
    )


def _assert_same(a, b):
    assert (a.catalog, a.epoch) == (b.catalog, b.epoch)
    np.testing.assert_array_equal(a.ids, b.ids)
    for name in ("ra", "dec", "pm_ra", "pm_dec", "parallax"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=RTOL)
    for group in ("magnitudes", "magnitude_errors", "colours", "flags"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert set(ga) == set(gb)
        for k in ga:
            np.testing.assert_array_equal(ga[k], gb[k])


def test_round_trip_through_astropy_table_with_units():
    stars = _stars()
    table = stars.to_table()
    assert table["ra"].unit == u.deg and table["pm_ra"].unit == u.mas / u.yr
    assert table["Vmag"].unit == u.mag and "B-V" in table.colnames
    np.testing.assert_allclose(table["ra"], np.rad2deg(stars.ra), rtol=RTOL)
    _assert_same(StarTable.from_table(table), stars)
    _assert_same(StarTable.from_table(QTable(table)), stars)


def test_to_pandas_keeps_units_in_attrs():
    frame = _stars().to_pandas()
    assert frame.attrs["units"]["ra"] == "deg" and frame.attrs["epoch"] == 2016.0
    assert len(frame) == 6 and "Vmag" in frame.columns


def test_vizier_like_table_converts_and_masks_to_nan():
    table = Table(
        {
            "ra": [10.0, 20.0] * u.deg,
            "dec": [1.0, -2.0] * u.deg,
            "Vmag": MaskedColumn([5.0, 6.0], mask=[False, True], unit=u.mag),
        }
    )
    stars = StarTable.from_table(table, catalog="viz", epoch=Time("J2000.0"))
    np.testing.assert_allclose(stars.ra, np.deg2rad([10.0, 20.0]), rtol=RTOL)
    assert stars.epoch == 2000.0 and np.isnan(stars.magnitude("V")[1])
    assert np.isnan(stars.parallax).all() and list(stars.ids) == [0, 1]


@pytest.mark.parametrize(
    "table, kwargs, match",
    [
        (Table({"dec": [1.0] * u.deg}), {"epoch": 2000.0}, "'ra'"),
        (Table({"ra": [1.0] * u.deg, "dec": [1.0] * u.deg}), {}, "epoch"),
        (Table({"ra": [1.0], "dec": [1.0] * u.deg}), {"epoch": 2000.0}, "'ra' has no unit"),
        (Table({"ra": [1.0] * u.m, "dec": [1.0] * u.deg}), {"epoch": 2000.0}, "'ra'"),
        (
            Table({"ra": [1.0] * u.deg, "dec": [1.0] * u.deg, "Vmag": [1.0] * u.Jy}),
            {"epoch": 2000.0},
            "'Vmag'",
        ),
    ],
)
def test_bad_tables_name_the_column(table, kwargs, match):
    with pytest.raises(ValueError, match=match):
        StarTable.from_table(table, **kwargs)
