"""The accelerator layout of the batched identifier (vmapped scenes) gives the CPU layout's
outcomes exactly (forced on CPU with ``vectorise=True``)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from startrack_jax import observe as ob
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, identify
from startrack_jax.starid import pyramid as pyr


def test_vmapped_scenes_equal_mapped_scenes():
    cfg = dataclasses.replace(PyramidConfig.v03(), max_false_match=1e-3, mirror_test=True)
    setup = thesis_setup("magnitude", cfg, false_star_rate=2.0)
    sc, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(9), 32)
    flip = np.array([-1.0, 1.0, 1.0])  # and their mirror images: the mirror test's second pass
    scenes = ob.Scenes(
        *(np.concatenate([a, a * f]) for a, f in ((sc.vectors, flip), (sc.magnitudes, 1))),
        np.concatenate([sc.colours] * 2),
        np.concatenate([sc.mask] * 2),
    )
    mapped = pyr.as_numpy(identify(setup.database, scenes, cfg, vectorise=False))
    vmapped = pyr.as_numpy(identify(setup.database, scenes, cfg, vectorise=True))
    for k in ("ids", "status", "n_kernels", "kernels"):
        np.testing.assert_array_equal(vmapped[k], mapped[k], err_msg=k)
    np.testing.assert_allclose(vmapped["attitudes"], mapped["attitudes"], atol=1e-12)
    np.testing.assert_allclose(vmapped["false_match"], mapped["false_match"], rtol=1e-12)
    status = set(mapped["status"].tolist())
    assert {pyr.Status.IDENTIFIED, pyr.Status.MIRROR_IMAGE} <= status  # both passes covered
