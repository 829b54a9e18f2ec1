"""The camera geometry: round trips, the pinhole limit, gradients, the renderer uses it."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from startrack_jax.projection import CameraGeometry, pixel_to_vector, project, vector_to_pixel


def test_round_trip_with_distortion():
    g = CameraGeometry(1024, 768, 5000.0, cx=510.2, cy=385.7, k1=-0.12, k2=0.3)
    xy = np.random.default_rng(0).uniform([-0.5, -0.5], [1023.5, 767.5], (500, 2))
    back, front = vector_to_pixel(g, pixel_to_vector(g, xy))
    assert bool(jnp.all(front))
    np.testing.assert_allclose(back, xy, atol=1e-9)


def test_pinhole_closed_form():
    # no distortion: the ray of pixel (x, y) is ((x - cx)/f, (y - cy)/f, 1) normalised
    g = CameraGeometry.from_fov(1024, 768, 11.4)
    f = 512 / math.tan(math.radians(5.7))
    xy = np.array([[0.0, 0.0], [1023.0, 767.0], [511.5, 383.5]])
    t = np.stack([(xy[:, 0] - 511.5) / f, (xy[:, 1] - 383.5) / f, np.ones(3)], 1)
    np.testing.assert_allclose(
        pixel_to_vector(g, xy), t / np.linalg.norm(t, axis=1)[:, None], atol=1e-15
    )
    assert float(g.fov_deg) == pytest.approx(11.4, abs=1e-12)


def test_distortion_direction():
    # k1 > 0: a measured position maps to a larger ideal radius (barrel distortion removed)
    g0, g1 = CameraGeometry(100, 100, 50.0), CameraGeometry(100, 100, 50.0, k1=0.1)
    v0, v1 = (
        pixel_to_vector(g0, jnp.array([90.0, 49.5])),
        pixel_to_vector(g1, jnp.array([90.0, 49.5])),
    )
    assert float(v1[0] / v1[2]) == pytest.approx(
        float(v0[0] / v0[2]) * (1 + 0.1 * (40.5 / 50) ** 2)
    )


def test_differentiable_in_focal_length_and_distortion():
    def x_of(params):
        f, k1 = params
        g = CameraGeometry(1024, 768, f, k1=k1)
        xy, _ = vector_to_pixel(g, jnp.array([0.05, 0.02, 1.0]))
        return xy[0]

    grad = jax.grad(x_of)((jnp.float64(5000.0), jnp.float64(0.0)))
    # at k1 = 0: x = cx + f u  → dx/df = u = 0.05; dx/dk1 = −f u ρ² (first order)
    assert float(grad[0]) == pytest.approx(0.05, rel=1e-9)
    assert float(grad[1]) == pytest.approx(-5000 * 0.05 * (0.05**2 + 0.02**2), rel=1e-6)


def test_project_inside_flags():
    g = CameraGeometry(100, 80, 100.0)
    xy, inside = project(g, jnp.eye(3), jnp.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0.1]]))
    assert list(np.asarray(inside)) == [True, False, False]
    np.testing.assert_allclose(xy[0], [49.5, 39.5])


def test_renderer_uses_the_same_geometry():
    from startrack_jax.sensor import project as render_project
    from startrack_jax.sensor import star1000_camera
    from startrack_jax.sensor.rendering import camera_geometry

    cam = star1000_camera()
    v = np.random.default_rng(1).normal(size=(50, 3)) * [0.1, 0.1, 1] + [0, 0, 3]
    v /= np.linalg.norm(v, axis=1)[:, None]
    x, y, _ = render_project(cam, v, np.eye(3))
    xy, _ = vector_to_pixel(camera_geometry(cam), v)
    np.testing.assert_array_equal(np.stack([x, y], 1), xy)


def test_bad_sizes():
    with pytest.raises(ValueError, match="positive integers"):
        CameraGeometry(0, 10, 5.0)
    with pytest.raises(ValueError, match="fov_deg"):
        CameraGeometry.from_fov(10, 10, 180.0)
