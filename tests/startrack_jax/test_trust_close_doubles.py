"""The calibration's "close doubles" set: each star's false companion where and as bright as
documented, the truth ids following their stars, scene i's companions from i alone."""

from __future__ import annotations

import jax
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.runners import trust

SEP = np.radians(np.array([30.0, 600.0]) / 3600)


def _scenes(b: int = 40, n: int = 6):
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.2, 0.2, (b, n, 2))
    v = np.concatenate([xy, np.ones((b, n, 1))], -1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    m = np.sort(rng.uniform(1, 5, (b, n)), axis=1)
    mask = np.ones((b, n), bool)
    mask[:, -1] = False  # a padding slot
    ids = np.where(mask, np.arange(n) + 100, -1)
    scenes = ob.Scenes(v, m, rng.normal(size=(b, n, 2)), mask)
    truth = ob.Truth(ids, np.tile(np.eye(3), (b, 1, 1)), mask.sum(1), np.zeros(b, bool))
    return scenes, truth


def test_companions_sit_within_the_separations_and_magnitudes_given():
    scenes, truth = _scenes()
    out, t = trust._with_close_doubles(jax.random.PRNGKey(1), 7, scenes, truth, 0.5, SEP)
    v, m, mask, ids = (np.asarray(x) for x in (out.vectors, out.magnitudes, out.mask, t.ids))
    assert v.shape == (40, 12, 3) and ids.shape == (40, 12)
    real = np.asarray(scenes.mask)
    companions = mask & (ids == -1)
    # Binomial(200 stars, 0.5): 100 ± 7; 5σ either way
    assert abs(companions.sum() - 0.5 * real.sum()) <= 5 * np.sqrt(real.sum() * 0.25)
    for i in range(40):
        stars = np.asarray(scenes.vectors)[i][real[i]]
        mags = np.asarray(scenes.magnitudes)[i][real[i]]
        for j in np.flatnonzero(companions[i]):
            sep = np.arccos(np.clip(stars @ v[i, j], -1, 1))
            k = np.argmin(sep)
            assert SEP[0] - 1e-12 <= sep[k] <= SEP[1] + 1e-12
            assert mags[k] <= m[i, j] <= mags[k] + 2
        assert np.all(np.diff(m[i][mask[i]]) >= 0)  # sorted by magnitude, padding last
        assert np.all(mask[i][: mask[i].sum()])
    # every catalogue star kept, with its own vector and magnitude
    kept = ids >= 0
    assert kept.sum() == real.sum()
    for i in range(40):
        for j in np.flatnonzero(kept[i]):
            src = ids[i, j] - 100
            np.testing.assert_array_equal(v[i, j], np.asarray(scenes.vectors)[i, src])
    assert np.all(np.isnan(np.asarray(out.colours)[companions]))


def test_scene_i_companions_depend_on_its_index_only():
    scenes, truth = _scenes()
    key = jax.random.PRNGKey(1)
    whole, _ = trust._with_close_doubles(key, 7, scenes, truth, 0.5, SEP)
    tail = ob.Scenes(
        *(
            np.asarray(x)[10:]
            for x in (scenes.vectors, scenes.magnitudes, scenes.colours, scenes.mask)
        )
    )
    tail_truth = ob.Truth(
        *(
            np.asarray(x)[10:]
            for x in (truth.ids, truth.attitudes, truth.n_detected, truth.truncated)
        )
    )
    part, _ = trust._with_close_doubles(key, 17, tail, tail_truth, 0.5, SEP)
    np.testing.assert_array_equal(np.asarray(part.vectors), np.asarray(whole.vectors)[10:])
    other, _ = trust._with_close_doubles(key, 8, scenes, truth, 0.5, SEP)
    assert not np.array_equal(np.asarray(other.mask), np.asarray(whole.mask))
