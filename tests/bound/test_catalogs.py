import numpy as np
import pytest

import bound
import photometry as ph
from startrack_jax.catalog import StarTable


def _table(n, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    nan = np.full(n, np.nan)
    mag = rng.uniform(0, 9, n)
    bv = rng.uniform(-0.3, 2.0, n)
    mag[3], bv[5] = np.nan, np.nan  # two stars without photometry
    return StarTable(
        catalog="test",
        ids=np.arange(n),
        ra=np.arctan2(v[:, 1], v[:, 0]),
        dec=np.arcsin(v[:, 2]),
        epoch=2000.0,
        pm_ra=nan,
        pm_dec=nan,
        parallax=nan,
        magnitudes={"V": mag},
        colours={("B", "V"): bv},
    )


def test_star_parameters_follow_photometry():
    table = _table(50)
    t, c, usable = bound.star_parameters(table)
    assert usable.sum() == 48 and np.isnan(t[3]) and np.isnan(c[5])
    ok = np.flatnonzero(usable)
    ref_t = ph.temperature_from_colour(table.colour("B", "V")[ok], "B", "V")
    np.testing.assert_allclose(t[ok], ref_t, rtol=1e-12)
    np.testing.assert_allclose(
        c[ok], ph.dilution_factor(table.magnitude("V")[ok], "V", ref_t), rtol=1e-12
    )


def test_catalog_bound_equals_direct_sum():
    table = _table(200)
    t, c, usable = bound.star_parameters(table)
    r = table.unit_vectors()[usable]
    f = bound.centroid_fisher(t[usable], c[usable], 0.05, 0.2)
    direct = float(bound.theta_rms(bound.attitude_fisher(r, f)))
    np.testing.assert_allclose(
        bound.catalog_bound(table, diameter=0.05, exposure=0.2), direct, rtol=1e-10
    )
    # the N brightest subset
    mag = table.magnitude("V")
    idx = np.argsort(np.where(usable, mag, np.inf))[:20]
    f20 = bound.centroid_fisher(t[idx], c[idx], 1.0, 1.0)
    ref = float(bound.theta_rms(bound.attitude_fisher(table.unit_vectors()[idx], f20)))
    np.testing.assert_allclose(bound.catalog_bound(table, n_brightest=20), ref, rtol=1e-10)


def test_accumulator_curve_chunks_and_merge():
    table = _table(300)
    edges = np.linspace(0, 9, 901)
    whole = bound.FisherAccumulator(edges).add_table(table)
    chunks = [table.select(np.arange(i, min(i + 70, 300))) for i in range(0, 300, 70)]
    streamed = bound.accumulate(chunks, accumulator=bound.FisherAccumulator(edges))
    a, b = bound.FisherAccumulator(edges), bound.FisherAccumulator(edges)
    a.add_table(chunks[0]), b.add_table(chunks[1])
    merged = a.merge(b)
    np.testing.assert_allclose(streamed.matrices, whole.matrices, rtol=1e-12, atol=0)
    assert whole.unusable == 2 and streamed.unusable == 2
    # rows 3 and 5 lack photometry
    assert merged.counts.sum() == len(chunks[0]) + len(chunks[1]) - 2
    # the last point of the curve is the whole catalogue's bound
    _, n, info = whole.curve()
    assert n[-1] == 298
    np.testing.assert_allclose(1 / info[-1], bound.catalog_bound(table) ** 2, rtol=1e-10)
    assert np.all(np.diff(info) >= 0)  # more stars never lose information
    with pytest.raises(ValueError, match="differ"):
        whole.merge(bound.FisherAccumulator(np.linspace(0, 9, 11)))


def test_photon_cut_drops_faint_stars():
    table = _table(300)
    acc = bound.FisherAccumulator(np.linspace(0, 9, 91), photon_cut=(1e-4, 1e-4))
    acc.add_table(table)
    t, c, usable = bound.star_parameters(table)
    n_bright = int(np.sum(bound.expected_photons(t[usable], c[usable], 1e-4, 1e-4) >= 1))
    assert acc.counts_cut.sum() == n_bright < acc.counts.sum()
    assert acc.theta_rms(photon_cut=True) > acc.theta_rms()


@pytest.mark.parametrize("uniform, slice_size", [(True, None), (False, None), (True, 777)])
def test_binned_sums_equal_a_per_star_numpy_sum(uniform, slice_size, monkeypatch):
    if slice_size:  # 5000 stars in 7 slices, the last one short
        monkeypatch.setattr(bound.catalogs, "SLICE", slice_size)
    rng = np.random.default_rng(7)
    n = 5000
    r = rng.normal(size=(n, 3))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    m = rng.uniform(-4.0, 27.0, n)  # some outside the default edges [-2, 25]
    t = rng.uniform(2500.0, 30000.0, n)
    c = 10 ** (-0.4 * m) * rng.uniform(1e-17, 1e-15, n)
    t[::97] = np.nan  # unusable
    edges = np.arange(-2.0, 25.0001, 0.5) if uniform else np.array([-2.0, 0.0, 3.0, 9.0, 25.0])
    acc = bound.FisherAccumulator(edges).add_stars(r, m, t, c)
    ok = np.isfinite(t)
    b = np.searchsorted(edges, m, side="right") - 1
    inside = ok & (b >= 0) & (b < len(edges) - 1)
    iota = np.asarray(bound.expected_photons(t[inside], c[inside], *acc.photon_cut))
    want = np.zeros((len(edges) - 1, 3, 3))
    want_cut = np.zeros_like(want)
    for k, ri, wi, bright in zip(
        b[inside], r[inside], c[inside] * t[inside] ** 5, iota >= 1.0, strict=True
    ):
        block = wi * (np.eye(3) - np.outer(ri, ri))
        want[k] += block
        want_cut[k] += block if bright else 0.0
    assert acc.unusable == np.sum(~ok) and acc.outside == np.sum(ok & ~inside)
    # tolerance: another summation order over ≤ 5000 terms, ≤ n·ε ≈ 1e-12 relative
    np.testing.assert_array_equal(acc.counts, np.bincount(b[inside], minlength=len(edges) - 1))
    np.testing.assert_allclose(acc.matrices, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(
        acc.matrices_cut, want_cut, rtol=1e-12, atol=1e-12 * np.abs(want).max()
    )
    assert 0 < acc.counts_cut.sum() < acc.counts.sum()
    log_iota = np.log10(iota).sum() + 0.4 * m[inside].sum()
    assert acc.iota_magnitude() == pytest.approx(log_iota / inside.sum() / 0.4, rel=1e-12)
