"""Continuous parameters are traced: a sweep over them compiles once, with the outcomes of
separate runs (issue 14, item 2): the simulator's FOV, m_offset and centroid-noise scale, the
identifier's δθ, magnitude and colour tolerances and acceptance threshold, and the pixel-level
camera's continuous parameters (the tracker's ``TrackingConfig`` is checked in
``test_tracking.py``)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from startrack_jax import observe as ob
from startrack_jax.catalog import load_hipparcos2
from startrack_jax.errors import UsageError
from startrack_jax.presets import thesis_setup
from startrack_jax.sensor import camera as cm
from startrack_jax.sensor import fixed_pattern as fp
from startrack_jax.sensor import rendering as rd
from startrack_jax.starid import PyramidConfig, identify, identify_reference, prepare_database
from startrack_jax.starid.pyramid import _identify_batch

from .compile_count import compiles
from .test_starid_pyramid import assert_same


def test_m_offset_sweep_compiles_the_simulator_once():
    hip = load_hipparcos2()
    # the index's p_min cut depends on m_offset: built once, at the most sensitive value
    base = ob.ObservationConfig(resolution=128, m_offset=0.0)
    index = ob.build_sky_index(hip.select(hip.magnitude("V") <= 7.0), base)
    key = jax.random.PRNGKey(0)
    counts = []
    ob.simulate(index, base, key, 64)  # compiles
    before = compiles()
    for m_offset in np.linspace(-1.0, 0.0, 6):
        scenes, _ = ob.simulate(index, dataclasses.replace(base, m_offset=m_offset), key, 64)
        counts.append(int(np.asarray(scenes.mask).sum()))
    assert compiles() == before
    # and the parameter does act: fewer detections at a less sensitive m_offset
    assert counts[0] < counts[-1]


def _small_index(fov_deg: float, m_offset: float = -0.42, limit: float = 6.0):
    hip = load_hipparcos2()
    cfg = ob.ObservationConfig(fov_deg=fov_deg, resolution=128, m_offset=m_offset)
    return ob.build_sky_index(hip.select(hip.magnitude("V") <= limit), cfg), cfg


def test_fov_sweep_compiles_once_and_gives_the_scenes_of_an_index_per_fov():
    wide, base = _small_index(30.0)
    key = jax.random.PRNGKey(3)
    ob.simulate(wide, base, key, 64)  # compiles
    before = compiles()
    swept = {}
    for fov in (12.0, 20.0, 30.0):
        swept[fov] = ob.simulate(wide, dataclasses.replace(base, fov_deg=fov), key, 64)
    assert compiles() == before
    # an index built for each FOV (its own, shorter candidate lists: another compiled shape)
    # gives the same scenes: the inside stars, their ranks and draws do not depend on the lists
    for fov in (12.0, 20.0):
        own, cfg = _small_index(fov)
        scenes, truth = ob.simulate(own, cfg, key, 64)
        got, got_truth = swept[fov]
        np.testing.assert_array_equal(np.asarray(got.mask), np.asarray(scenes.mask))
        np.testing.assert_array_equal(np.asarray(got_truth.ids), np.asarray(truth.ids))
        np.testing.assert_allclose(np.asarray(got.vectors), np.asarray(scenes.vectors), atol=1e-15)
    n = [int(np.asarray(swept[f][0].mask).sum()) for f in (12.0, 20.0, 30.0)]
    assert n[0] < n[1] < n[2]


def test_an_index_refuses_a_config_that_would_see_stars_it_lacks():
    # V <= 7: the build at m_offset = -0.42 cuts stars (p < 1e-7) from V ≈ 6.3 on
    index, base = _small_index(20.0, m_offset=-0.42, limit=7.0)
    assert 6.0 < index.brightest_dropped <= 7.0
    key = jax.random.PRNGKey(0)
    with pytest.raises(UsageError, match="covers fov_deg <= 20.0"):
        ob.simulate(index, dataclasses.replace(base, fov_deg=20.5), key, 4)
    with pytest.raises(UsageError, match="cut stars this config detects"):
        ob.simulate(index, dataclasses.replace(base, m_offset=-0.2), key, 4)
    # a less sensitive m_offset, or curves that detect nothing the index cut, are served
    ob.simulate(index, dataclasses.replace(base, m_offset=-0.8), key, 4)
    plain = ob.plain_curves(sigma_px=0.1, magnitude_limit=6.0)
    ob.simulate(index, dataclasses.replace(base, m_offset=0.0, curves=plain), key, 4)


def test_centroid_noise_scale_sweep_compiles_once():
    index, base = _small_index(20.0)
    base = dataclasses.replace(base, order="magnitude")  # an order the centroids do not change
    curves = ob.analytic_curves()
    key = jax.random.PRNGKey(1)
    # compiles the simulator (and the eager scaling of the curve)
    ob.simulate(index, dataclasses.replace(base, curves=curves.with_centroid_scale(3.0)), key, 32)
    before = compiles()
    plane, ids = [], []
    for scale in (0.5, 1.0, 2.0):
        cfg = dataclasses.replace(base, curves=curves.with_centroid_scale(scale))
        scenes, truth = ob.simulate(index, cfg, key, 32)
        v = np.asarray(scenes.vectors)[np.asarray(scenes.mask)]
        plane.append(v[:, :2] / v[:, 2:])  # tangent plane, where the noise is added
        ids.append(np.asarray(truth.ids))
    assert compiles() == before
    # the same detections (detection is not scaled), the offsets from the 0.5 scene 0.5 : 1.5
    np.testing.assert_array_equal(ids[0], ids[2])
    np.testing.assert_allclose(plane[2] - plane[0], 3 * (plane[1] - plane[0]), rtol=0, atol=1e-14)


def test_tolerance_sweep_shares_one_database_and_one_compile_with_the_reference_outcomes():
    setup = thesis_setup("magnitude", PyramidConfig.v03(), false_star_rate=1.0)
    scenes, _ = ob.simulate(setup.index, setup.observation, jax.random.PRNGKey(8), 300)
    prepared = prepare_database(setup.database, 220.0)
    base = dataclasses.replace(setup.pyramid, max_false_match=1e-3, min_sep_deg=1.2)
    sweep = [
        dict(tolerance_arcsec=130.0),
        dict(tolerance_arcsec=220.0, magnitude_tolerance=0.6),
        dict(
            tolerance_arcsec=170.0,
            colour_tolerances=(0.5, 1.2),
            max_false_match=1e-6,
            min_sep_deg=1.5,
        ),
    ]
    identify(prepared, scenes, dataclasses.replace(base, **sweep[0]))  # compiles
    before = compiles()
    for change in sweep:
        cfg = dataclasses.replace(base, **change)
        out = identify(prepared, scenes, cfg)
        assert_same(identify_reference(setup.database, scenes, cfg), out, str(change))
    assert compiles() == before
    with pytest.raises(ValueError, match="prepared for"):
        identify(prepared, scenes, dataclasses.replace(base, tolerance_arcsec=221.0))
    # batches of 257 … 300 scenes run padded to 512: one identifier program for all, and each
    # scene's outcome is the one it had in the whole batch
    programs = _identify_batch._cache_size()
    for b in (257, 299):
        part = identify(prepared, jax.tree.map(lambda x: x[:b], scenes), cfg)
        whole = jax.tree.map(lambda x: x[:b], out)
        for name in ("ids", "status", "n_kernels", "kernels"):
            np.testing.assert_array_equal(getattr(part, name), getattr(whole, name), name)
    assert _identify_batch._cache_size() == programs


def test_camera_parameter_sweep_compiles_the_renderer_once():
    """Exposure, read noise, fill factor and focal length are traced leaves of ``Camera``:
    rendering a sweep over them reuses one program, and each value acts as its closed form
    says (references: the eager kernels, and the pinhole projection in numpy)."""
    cam = cm.star1000_camera(nx=64, ny=48)
    state = fp.sensor_state(cam, jax.random.PRNGKey(1))
    rng = np.random.default_rng(4)
    # tangent-plane offsets well inside the frame, as unit vectors
    tangent = np.column_stack([rng.uniform(-0.004, 0.004, (6, 2)), np.ones(6)])
    vectors = tangent / np.linalg.norm(tangent, axis=1, keepdims=True)
    field = rd.StarField.from_arrays(vectors, rng.uniform(2.0, 5.0, 6))
    key = jax.random.PRNGKey(2)
    rd.render(cam, field, jnp.eye(3), key, state)  # compiles
    before = compiles()
    sweep = [
        dict(exposure_s=t, read_noise_e=r, fill_factor=f, focal_length_m=cam.focal_length_m * s)
        for t, r, f, s in [(0.05, 5.0, 0.5, 0.9), (0.1, 20.0, 0.7, 1.0), (0.4, 60.0, 1.0, 1.1)]
    ]
    cameras = [dataclasses.replace(cam, **kw) for kw in sweep]
    out = [rd.render(c, field, jnp.eye(3), key, state) for c in cameras]
    assert compiles() == before
    for kw, c, (frame, truth) in zip(sweep, cameras, out, strict=True):
        # pinhole: x = (nx − 1)/2 + (f/p) v_x/v_z (numpy, float64 rounding of three operations)
        f_px = kw["focal_length_m"] / cam.pitch_m
        np.testing.assert_allclose(
            np.asarray(truth.x), (cam.nx - 1) / 2 + f_px * vectors[:, 0] / vectors[:, 2], rtol=1e-14
        )
        # the traced program's frame is the eager kernels' at this camera's values: the mean
        # image to float64 rounding, the ADU codes exactly (same key; a code could differ only
        # if a level fell within ~1e-12 ADU of a rounding edge)
        eager = rd.expected_image(c, field, jnp.eye(3), state)
        np.testing.assert_allclose(
            np.asarray(frame.expected), np.asarray(eager) / np.asarray(state.gain), rtol=1e-12
        )
        adu = rd.digitise(c, state, rd.sample_electrons(c, state, frame.expected, key))
        np.testing.assert_array_equal(np.asarray(frame.adu), np.asarray(adu))
