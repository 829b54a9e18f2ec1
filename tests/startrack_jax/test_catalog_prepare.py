"""READCAT/PROC_CAT (``catalog.prepare``: §3.2, §4.2–4.3, app. B.1.3–B.1.4) and stellar
aberration (``catalog.aberration``: app. B.1.1)."""

from __future__ import annotations

import time

import astropy.units as u
import erfa
import jax
import numpy as np
import pytest
from astropy.coordinates import Distance, SkyCoord
from astropy.time import Time
from scipy.spatial import cKDTree

from startrack_jax.catalog import load_hipparcos2
from startrack_jax.catalog.aberration import SPEED_OF_LIGHT, aberrate
from startrack_jax.catalog.prepare import merge_close_stars, prepare_catalog
from startrack_jax.catalog.readcat import (
    INSTRUMENTAL_BAND,
    instrumental_magnitude,
    propagate_proper_motion,
    read_catalog,
)
from startrack_jax.catalog.star_counts import star_count_fit, table_3_1
from startrack_jax.catalog.table import MAS, StarTable

ARCSEC = np.pi / (180.0 * 3600.0)
DEG = np.pi / 180.0


def _table(
    ra_deg,
    dec_deg,
    v,
    b_v=None,
    v_i=None,
    pm_ra_mas=None,
    pm_dec_mas=None,
    plx_mas=None,
    epoch=1991.25,
    multiple=None,
) -> StarTable:
    n = len(ra_deg)
    col = lambda x, fill: np.full(n, fill) if x is None else np.asarray(x, dtype=float)  # noqa: E731
    return StarTable(
        catalog="test",
        ids=np.arange(1, n + 1, dtype=np.int64),
        ra=col(ra_deg, 0) * DEG,
        dec=col(dec_deg, 0) * DEG,
        epoch=epoch,
        pm_ra=col(pm_ra_mas, 0.0) * MAS,
        pm_dec=col(pm_dec_mas, 0.0) * MAS,
        parallax=col(plx_mas, np.nan) * MAS,
        magnitudes={"V": col(v, 0)},
        magnitude_errors={"V": np.full(n, 0.01)},
        colours={("B", "V"): col(b_v, 0.5), ("V", "I"): col(v_i, 0.6)},
        colour_errors={("B", "V"): np.full(n, 0.02)},
        flags={"multiple": np.zeros(n, bool) if multiple is None else np.asarray(multiple)},
    )


def _angle(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Angle between unit vectors [rad], accurate for tiny angles."""
    u1, u2 = np.asarray(u1), np.asarray(u2)
    return np.arctan2(np.linalg.norm(np.cross(u1, u2), axis=-1), np.sum(u1 * u2, axis=-1))


# ---------------------------------------------------------------------------------------------
# proper motion (app. B.1.3)

# (name, α [deg], δ [deg], μ_α* [mas/yr], μ_δ [mas/yr], ϖ [mas]), close to the Hipparcos values
STARS = [
    ("Barnard's star", 269.45208, 4.69339, -798.58, 10328.12, 548.31),
    ("Kapteyn's star", 77.91900, -45.01837, 6505.08, -5730.84, 255.66),
    ("Arcturus", 213.91530, 19.18241, -1093.39, -1999.40, 88.83),
    ("Polaris", 37.94614, 89.26411, 44.48, -11.85, 7.54),
    ("near RA 0", 359.99910, 12.5, 150.0, -40.0, 20.0),
    ("no parallax", 101.3, -87.9, 35.0, -22.0, np.nan),
]


def test_proper_motion_matches_astropy_space_motion():
    ra, dec, pmra, pmdec, plx = (np.array(c, dtype=float) for c in list(zip(*STARS))[1:])
    table = _table(ra, dec, np.full(len(ra), 5.0), pm_ra_mas=pmra, pm_dec_mas=pmdec, plx_mas=plx)
    moved = propagate_proper_motion(table, 2016.25)  # 25 years
    assert moved.epoch == 2016.25

    # no parallax: a large distance (1 kpc keeps the speed ≪ c for astropy's relativistic model)
    distance = Distance(np.where(np.isnan(plx), 1000.0, 1000.0 / plx), u.pc)
    ref = SkyCoord(
        ra=ra * u.deg,
        dec=dec * u.deg,
        pm_ra_cosdec=pmra * u.mas / u.yr,
        pm_dec=pmdec * u.mas / u.yr,
        distance=distance,
        radial_velocity=np.zeros(len(ra)) * u.km / u.s,
        obstime=Time(1991.25, format="jyear"),
    ).apply_space_motion(new_obstime=Time(2016.25, format="jyear"))
    ref_u = ref.cartesian.xyz.value.T / ref.distance.value[:, None]
    sep_mas = _angle(moved.unit_vectors(), ref_u) / MAS
    moved_deg = _angle(moved.unit_vectors(), table.unit_vectors()) / DEG
    for (name, *_), s, d in zip(STARS, sep_mas, moved_deg, strict=True):
        print(f"{name:15s} moved {d * 3600:8.2f}″  |ours − astropy| = {s * 1000:.3f} µas")
    assert np.all(sep_mas <= 1.0)
    assert np.all(sep_mas <= 0.01)  # in fact µas: both are rigorous straight-line motion
    assert np.all((moved.ra >= 0) & (moved.ra < 2 * np.pi))
    # proper motion at the new epoch as well
    np.testing.assert_allclose(
        moved.pm_ra / MAS, ref.pm_ra_cosdec.to_value(u.mas / u.yr), atol=1e-3
    )
    np.testing.assert_allclose(moved.pm_dec / MAS, ref.pm_dec.to_value(u.mas / u.yr), atol=1e-3)


def test_proper_motion_round_trip_and_missing_values():
    ra, dec, pmra, pmdec, plx = (np.array(c, dtype=float) for c in list(zip(*STARS))[1:])
    pmra[1] = np.nan  # Kapteyn without proper motion stays where it is
    table = _table(ra, dec, np.full(len(ra), 5.0), pm_ra_mas=pmra, pm_dec_mas=pmdec, plx_mas=plx)
    moved = propagate_proper_motion(table, 2020.0)
    assert moved.ra[1] == table.ra[1] and moved.dec[1] == table.dec[1]
    assert np.isnan(moved.parallax[-1])
    # Back again: the straight line gains a radial velocity (μ·u)/s that StarTable cannot hold,
    # so the round trip closes only to third order, (μ Δt)³: 0.6 mas for Barnard's star (and
    # its proper motion to (μ Δt)² μ, 0.003 mas/yr).
    back = propagate_proper_motion(moved, 1991.25)
    ok = np.isfinite(table.pm_ra)
    mu_dt = np.hypot(table.pm_ra, table.pm_dec)[ok] * 28.75
    miss = _angle(back.unit_vectors(), table.unit_vectors())
    assert np.all(miss[ok] <= mu_dt**3 + 1e-15) and miss[0] < MAS
    np.testing.assert_allclose(back.pm_ra[ok], table.pm_ra[ok], rtol=0, atol=0.01 * MAS)
    np.testing.assert_allclose(back.parallax[ok], table.parallax[ok], rtol=1e-5)


# ---------------------------------------------------------------------------------------------
# aberration (app. B.1.1)


def _meridian(n: int = 20001) -> np.ndarray:
    """Directions at angles θ ∈ (0, π) from +z (the velocity direction below)."""
    theta = np.linspace(0.0, np.pi, n)[1:-1]
    return np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=1)


def test_exact_minus_approximate_is_table_b1_last_row():
    """Table B.1, last row: Eq. (B.1) vs (B.2) differ by at most 0.00083″ (LEO, 38.06 km/s)."""
    r = _meridian()
    v = np.array([0.0, 0.0, 38.06e3])
    gap = _angle(np.asarray(aberrate(r, v, exact=True)), np.asarray(aberrate(r, v, exact=False)))
    worst = gap.max() / ARCSEC
    print(f"max |Eq. B.2 − Eq. B.1| at 38.06 km/s: {worst:.6f}″ (Table B.1: 0.00083″)")
    assert round(worst, 5) == 0.00083
    beta = 38.06e3 / SPEED_OF_LIGHT
    assert worst == pytest.approx(beta**2 / 4 / ARCSEC, rel=1e-3)  # (β²/4) sin 2θ at 45°


@pytest.mark.parametrize(
    "speed_km_s, table_arcsec", [(38.06, 26.18), (15.7, 10.80), (7.78, 5.35), (4.03, 2.77)]
)
def test_aberration_size_matches_table_b1(speed_km_s, table_arcsec):
    """Table B.1: maximum (residual) aberration for a velocity (error) of the given size."""
    r = _meridian()
    shift = _angle(np.asarray(aberrate(r, np.array([0.0, 0.0, speed_km_s * 1e3]))), r)
    assert shift.max() / ARCSEC == pytest.approx(table_arcsec, abs=0.01)


@pytest.mark.parametrize("speed_m_s", [30e3, 0.5 * SPEED_OF_LIGHT])
def test_exact_aberration_is_eq_b2(speed_m_s):
    """tan(θ′/2) = √((c − v)/(c + v)) tan(θ/2), and θ′ = π/2 − arcsin β at θ = π/2."""
    r = _meridian()
    apparent = np.asarray(aberrate(r, np.array([0.0, 0.0, speed_m_s])))
    theta = np.arccos(r[:, 2])
    beta = speed_m_s / SPEED_OF_LIGHT
    theta_b2 = 2.0 * np.arctan(np.sqrt((1 - beta) / (1 + beta)) * np.tan(theta / 2))
    theta_ours = _angle(apparent, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(theta_ours, theta_b2, rtol=0, atol=1e-12)
    side = np.asarray(aberrate(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, speed_m_s])))
    assert _angle(side, np.array([1.0, 0.0, 0.0])) == pytest.approx(np.arcsin(beta), rel=1e-12)


def test_exact_aberration_matches_erfa():
    """ERFA's eraAb (SOFA iauAb, used by astropy for GCRS/CIRS) with the Sun far away (its solar
    potential term SRS/s then vanishes): agreement to 1e-15 rad ≈ 0.2 nas."""
    rng = np.random.default_rng(3)
    r = rng.normal(size=(500, 3))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    v = np.array([-12.3e3, 25.1e3, 10.9e3])  # Earth's orbital speed, ≈ 30 km/s
    beta = v / SPEED_OF_LIGHT
    ref = erfa.ab(r, beta, 1e12, np.sqrt(1 - beta @ beta))
    assert _angle(np.asarray(aberrate(r, v)), ref).max() < 1e-15
    jitted = jax.jit(aberrate, static_argnames="exact")
    np.testing.assert_allclose(np.asarray(jitted(r, v)), np.asarray(aberrate(r, v)), atol=1e-16)
    assert np.asarray(jitted(r, v)).dtype == np.float64


# ---------------------------------------------------------------------------------------------
# READCAT (§4.2.1)


def test_read_catalog_limit_flags_epoch_and_eq_4_1():
    table = _table(
        [10.0, 20.0, 30.0, 40.0],
        [0.0, 10.0, 20.0, 30.0],
        [4.0, 6.9, 7.1, 5.0],
        b_v=[0.1, 1.0, 0.5, -0.2],
        v_i=[0.2, 1.1, 0.6, -0.1],
        pm_ra_mas=[1000.0, 0.0, 0.0, 0.0],
        multiple=[False, False, False, True],
    )
    mi = instrumental_magnitude(table, k_bv=0.3, k_vi=-0.2)
    np.testing.assert_allclose(
        mi, [4.0 + 0.03 - 0.04, 6.9 + 0.3 - 0.22, 7.1 + 0.15 - 0.12, 5.0 - 0.06 + 0.02]
    )
    out = read_catalog(table, 7.0)
    assert list(out.ids) == [1, 2, 4]
    np.testing.assert_array_equal(out.magnitude(INSTRUMENTAL_BAND), out.magnitude("V"))
    out = read_catalog(table, 7.0, epoch=2001.25, exclude_multiple=True, k_bv=0.3, k_vi=-0.2)
    assert list(out.ids) == [1, 2] and out.epoch == 2001.25
    assert (out.ra[0] - table.ra[0]) / MAS == pytest.approx(10_000.0, rel=1e-6)
    np.testing.assert_allclose(out.magnitude(INSTRUMENTAL_BAND), mi[:2])


# ---------------------------------------------------------------------------------------------
# PROC_CAT (§4.2.2, §4.3, app. B.1.4)


def _centre(table: StarTable, weights: np.ndarray) -> np.ndarray:
    r = (weights[:, None] * table.unit_vectors()).sum(axis=0)
    return r / np.linalg.norm(r)


def test_two_close_stars_merge_into_photometric_centre():
    table = _table(
        [50.0, 50.01, 80.0],
        [20.0, 20.0, -5.0],
        [5.0, 6.0, 4.5],
        b_v=[0.0, 1.5, 0.3],
        v_i=[0.0, 1.6, 0.4],
        pm_ra_mas=[10.0, -20.0, 0.0],
        pm_dec_mas=[5.0, 5.0, 1.0],
        plx_mas=[10.0, 4.0, 2.0],
        multiple=[False, True, False],
    )
    merged, stats = merge_close_stars(table)
    assert stats.input_stars == 3 and stats.output_stars == 2 and stats.groups_merged == 1
    assert stats.stars_merged == 2 and stats.iterations == 1 and stats.largest_group == 2
    assert list(merged.ids) == [3, 1]  # sorted by magnitude; the group keeps the brighter's id
    assert list(merged.flags["merged"]) == [False, True]
    assert list(merged.flags["multiple"]) == [False, True]

    pair = table.select(np.array([0, 1]))
    fv = 10 ** (-0.4 * pair.magnitude("V"))
    fb = 10 ** (-0.4 * (pair.magnitude("V") + pair.colour("B", "V")))
    fi = 10 ** (-0.4 * (pair.magnitude("V") - pair.colour("V", "I")))
    v = -2.5 * np.log10(fv.sum())
    assert merged.magnitude("V")[1] == pytest.approx(v, abs=1e-12)
    assert merged.colour("B", "V")[1] == pytest.approx(-2.5 * np.log10(fb.sum()) - v, abs=1e-12)
    assert merged.colour("V", "I")[1] == pytest.approx(v + 2.5 * np.log10(fi.sum()), abs=1e-12)
    assert merged.magnitude_errors["V"][1] == pytest.approx(
        0.01 * np.sqrt((fv**2).sum()) / fv.sum()
    )
    assert _angle(merged.unit_vectors()[1], _centre(pair, fv)) < 1e-12
    assert merged.parallax[1] / MAS == pytest.approx((fv * [10.0, 4.0]).sum() / fv.sum())
    assert merged.pm_ra[1] / MAS == pytest.approx((fv * [10.0, -20.0]).sum() / fv.sum(), rel=1e-6)
    # the single star is copied unchanged
    assert merged.ra[0] == table.ra[2] and merged.magnitude("V")[0] == 4.5

    # §4.3: option b in band B, and option a (sum of B, V, I) give other photometric centres
    in_b, _ = merge_close_stars(table, colour_option="b", band="B")
    in_a, _ = merge_close_stars(table, colour_option="a")
    assert _angle(in_b.unit_vectors()[in_b.ids == 1][0], _centre(pair, fb)) < 1e-12
    assert _angle(in_a.unit_vectors()[in_a.ids == 1][0], _centre(pair, fb + fv + fi)) < 1e-12
    shift = _angle(_centre(pair, fb), _centre(pair, fv)) / ARCSEC
    assert shift > 1.0  # the blue star pulls the B centre by arcseconds
    with pytest.raises(ValueError):
        merge_close_stars(table, colour_option="c")


def test_chain_needs_two_passes():
    """Fig. 4.3: A–B and B–C within the radius, A–C not; pass 1 merges A (pivot) with B, pass 2
    the photometric centre AB with C."""
    table = _table([0.0, 0.045, 0.055, 180.0], [0.0, 0.0, 0.0, 0.0], [3.0, 4.0, 5.0, 6.0])
    merged, stats = merge_close_stars(table, radius_deg=0.05)
    assert stats.iterations == 2 and stats.output_stars == 2 and stats.largest_group == 3
    f = 10 ** (-0.4 * np.array([3.0, 4.0, 5.0]))
    assert _angle(merged.unit_vectors()[0], _centre(table.select(np.arange(3)), f)) < 1e-12
    assert merged.magnitude("V")[0] == pytest.approx(-2.5 * np.log10(f.sum()))
    again, stats = merge_close_stars(merged)
    assert stats.iterations == 0 and stats.groups_merged == 0


def test_merge_before_trimming():
    """§4.2.1: a companion fainter than the limit still moves the bright star's centre."""
    table = _table([120.0, 120.02], [-30.0, -30.0], [4.0, 9.0])
    prepared, stats = prepare_catalog(table, magnitude_limit=7.0)
    trimmed_first, _ = merge_close_stars(read_catalog(table, 7.0))
    assert stats.groups_merged == 1 and len(prepared) == 1 and len(trimmed_first) == 1
    f = 10 ** (-0.4 * np.array([4.0, 9.0]))
    assert _angle(prepared.unit_vectors()[0], _centre(table, f)) < 1e-12
    assert _angle(prepared.unit_vectors()[0], trimmed_first.unit_vectors()[0]) / ARCSEC > 0.5


# ---------------------------------------------------------------------------------------------
# Hipparcos-2, all 117,955 stars


@pytest.fixture(scope="module")
def hip2_merged():
    hip2 = load_hipparcos2()
    start = time.perf_counter()
    merged, stats = merge_close_stars(hip2, radius_deg=0.05)
    return hip2, merged, stats, time.perf_counter() - start


def test_hip2_merge_is_fast_complete_and_idempotent(hip2_merged):
    hip2, merged, stats, seconds = hip2_merged
    print(f"hip2 merge: {seconds:.2f} s, {stats}")
    assert seconds < 20.0
    assert stats.input_stars == len(hip2) and stats.output_stars == len(merged)
    assert stats.output_stars == stats.input_stars - stats.stars_merged + stats.groups_merged
    assert np.all(np.diff(merged.magnitude("V")) >= 0)
    chord = 2 * np.sin(0.05 * DEG / 2)
    assert len(cKDTree(merged.unit_vectors()).query_pairs(chord)) == 0  # nothing left to merge

    again, stats2 = merge_close_stars(merged, radius_deg=0.05)
    assert stats2.iterations == 0 and stats2.output_stars == len(merged)
    for name in ("ids", "ra", "dec", "pm_ra", "pm_dec", "parallax"):
        np.testing.assert_array_equal(getattr(again, name), getattr(merged, name), err_msg=name)
    for group in ("magnitudes", "magnitude_errors", "colours", "colour_errors", "flags"):
        a, b = getattr(again, group), getattr(merged, group)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{group}[{key}]")


def test_hip2_counts_and_eq_3_1_fit(hip2_merged):
    """Eq. (3.1) on merged Hipparcos-2 V between V = 3 and 7.

    Range: the thesis' catalogues stop at V = 7.0 (15,513 stars, §5.4.2), and Hipparcos is only
    complete to V ≈ 7.3–9 (fitting to V = 8 already bends b down to ≈ 0.47); below V = 3 there
    are < 200 stars. Tolerance: our V is Hp through Bessell (2000) from Hipparcos-2, not the
    Hipparcos-1 V (field H5) of the thesis, so counts differ by a few per cent (1653 vs 1612 at
    V = 5): b within 0.01 and the fitted counts at V = 5 and 7 within 5 %. a is the
    extrapolation to V = 0, anticorrelated with b (δ log10 a ≈ −6 δb), hence 15 %.
    """
    _, merged, _, _ = hip2_merged
    v = merged.magnitude("V")
    n5, n7 = int(np.sum(v <= 5.0)), int(np.sum(v <= 7.0))
    a, b = star_count_fit(v, 3.0, 7.0)
    print(f"merged hip2: {n5} stars to V = 5.0 (thesis 1612), {n7} to V = 7.0 (thesis 15,513)")
    print(f"Eq. 3.1 fit V 3–7: a = {a:.6f}, b = {b:.5f} (thesis a = 5.520546, b = 0.49386)")
    assert n5 == pytest.approx(1612, rel=0.03) and n7 == pytest.approx(15513, rel=0.03)
    assert b == pytest.approx(0.49386, abs=0.01)
    assert a == pytest.approx(5.520546, rel=0.15)
    for m in (5.0, 7.0):
        assert a * 10 ** (b * m) == pytest.approx(5.520546 * 10 ** (0.49386 * m), rel=0.05)


def test_star_count_fit_recovers_power_law_and_table_3_1():
    m = np.log10(np.arange(1, 20001) / 5.5) / 0.5  # N(≤ m) = 5.5 · 10^(0.5 m) exactly
    a, b = star_count_fit(m, 2.0, 7.0)
    assert a == pytest.approx(5.5, rel=1e-9) and b == pytest.approx(0.5, rel=1e-9)
    # Table 3.1 (thesis b); 4.45 % is printed as 4.5 (rounded twice), hence 0.06 points
    table = [4.5, 10.7, 20.3, 36.5, 49.5, 67.9, 89.7, 98.9]
    np.testing.assert_allclose(100 * table_3_1(0.49386), table, atol=0.06)
