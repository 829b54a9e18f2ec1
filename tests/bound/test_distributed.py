"""bound.accumulate_distributed on Dask equals bound.accumulate in one process (2MASS files)."""

from __future__ import annotations

import numpy as np
import pytest

import bound
from bound.distributed import accumulate_distributed
from startrack_jax.catalog.twomass import iter_2mass
from tests.startrack_jax.test_catalog_readers import _psc, _write

pytest.importorskip("dask")

MODEL = bound.StarModel("J", ("J", "H"))
ROWS = 300


def _random_rows(n: int, rng: np.random.Generator) -> list[str]:
    """PSC records with random sky positions and J, H, Ks in 5–15 mag, J−H in −0.2..1.0;
    every 50th row has a "U" (upper-limit) J, so the bound must skip it."""
    ra = rng.uniform(0.0, 360.0, n)
    dec = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    j = rng.uniform(6.0, 15.0, n)
    h = np.clip(j - rng.uniform(-0.2, 1.0, n), 5.0, 15.0)
    ks = np.clip(h - rng.uniform(-0.1, 0.4, n), 5.0, 15.0)
    return [
        _psc(
            ra=f"{ra[i]:.6f}",
            decl=f"{dec[i]:+.6f}",
            j_m=f"{j[i]:.3f}",
            h_m=f"{h[i]:.3f}",
            k_m=f"{ks[i]:.3f}",
            ph_qual="UAA" if i % 50 == 7 else "AAA",
        )
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def psc_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("psc")
    rng = np.random.default_rng(2017)
    # equal sizes: every chunk has the same shape, so JAX compiles star_parameters once
    return [_write(tmp / f"psc_a{c}.gz", _random_rows(ROWS, rng)) for c in "abc"]


@pytest.fixture(scope="module")
def single_process(psc_files):
    """bound.accumulate over all chunks of all files in this process."""
    return bound.accumulate(iter_2mass(psc_files, chunk_rows=ROWS), MODEL)


def _load(path):
    return iter_2mass([path])


@pytest.mark.parametrize("scheduler", ["synchronous", "threads"])
def test_distributed_equals_single_process(psc_files, single_process, scheduler):
    ref = single_process
    got = accumulate_distributed(psc_files, _load, MODEL, scheduler=scheduler)
    assert ref.unusable == 18 and ref.counts.sum() == 3 * ROWS - 18  # 6 "U" rows a file
    np.testing.assert_array_equal(got.edges, ref.edges)
    for name in ("counts", "counts_cut"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    for name in ("matrices", "matrices_cut"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-12, atol=0)
    assert (got.unusable, got.outside) == (ref.unusable, ref.outside)
    np.testing.assert_allclose(got.log_iota_offset, ref.log_iota_offset, rtol=1e-12)
    np.testing.assert_allclose(got.theta_rms(), ref.theta_rms(), rtol=1e-12)


def test_distributed_bins_cut_and_no_partitions(psc_files):
    edges, cut = np.linspace(4.0, 16.0, 241), (0.01, 0.001)
    got = accumulate_distributed(
        psc_files[:1],
        lambda p: iter_2mass([p]),
        MODEL,
        edges=edges,
        photon_cut=cut,
        scheduler="synchronous",
    )
    ref = bound.accumulate(iter_2mass(psc_files[:1]), MODEL, bound.FisherAccumulator(edges, cut))
    assert got.photon_cut == cut and got.counts.sum() == ROWS - 6 and got.outside == 0
    assert 0 < got.counts_cut.sum() < got.counts.sum()  # the cut falls at J ≈ 8–10
    np.testing.assert_array_equal(got.edges, edges)
    np.testing.assert_array_equal(got.counts_cut, ref.counts_cut)
    np.testing.assert_allclose(got.matrices_cut, ref.matrices_cut, rtol=1e-12, atol=0)
    empty = accumulate_distributed([], _load, MODEL)
    assert empty.counts.sum() == 0 and empty.photon_cut == (0.1, 0.01)
