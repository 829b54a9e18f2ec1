"""``plots``: each helper draws exactly its data, on the given axes or on a new Figure that
pyplot never sees."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from startrack_jax import observe as ob  # noqa: E402
from startrack_jax.plots import (  # noqa: E402
    plot_curves,
    plot_error_histogram,
    plot_scene,
    plot_sky_map,
)


def test_no_pyplot_figure_is_made_without_an_axes():
    before = plt.get_fignums()
    ax = plot_error_histogram(np.arange(5), np.logspace(-1, 3, 6))
    assert plt.get_fignums() == before and ax.figure is not None


def test_error_histogram_draws_the_counts_from_bin_1_with_empty_bins_at_half():
    hist = np.array([7, 0, 3, 12, 0, 1])
    edges = np.array([0.0, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4])
    fig, ax = plt.subplots()
    assert plot_error_histogram(hist, edges, ax) is ax
    (stairs,) = ax.patches
    values, drawn_edges, baseline = stairs.get_data()
    np.testing.assert_array_equal(values, [0.5, 3, 12, 0.5, 1])
    np.testing.assert_array_equal(drawn_edges, edges[1:])
    assert baseline == 0.5
    assert sorted(line.get_xdata()[0] for line in ax.lines) == [3600, 30 * 3600]
    plt.close(fig)


def test_sky_map_puts_right_ascension_increasing_to_the_left():
    ra = np.array([0.1, 3.0, 3.3, 6.2])  # none at π exactly
    dec = np.array([0.5, -0.2, 0.0, 1.2])
    ax = plot_sky_map(ra, dec, np.arange(4.0), label="v")
    offsets = ax.collections[0].get_offsets()
    np.testing.assert_allclose(offsets[:, 0], -np.angle(np.exp(1j * ra)), atol=1e-12)
    assert ax.get_xticklabels()[5].get_text() == "0h"  # the centre tick
    np.testing.assert_allclose(offsets[:, 1], dec)
    np.testing.assert_array_equal(ax.collections[0].get_array(), np.arange(4.0))


def test_scene_is_the_gnomonic_projection_of_the_unmasked_stars():
    tan_x, tan_y = np.array([0.05, -0.1, 0.02]), np.array([0.0, 0.07, -0.03])
    v = np.stack([tan_x, tan_y, np.ones(3)], axis=1)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    ax = plot_scene(v, np.array([3.0, 5.0, 7.0]), np.array([True, False, True]))
    offsets = ax.collections[0].get_offsets()
    np.testing.assert_allclose(offsets, np.degrees(np.stack([tan_x, tan_y], 1)[[0, 2]]))
    sizes = ax.collections[0].get_sizes()
    assert sizes[0] > sizes[1]  # the brighter star is drawn larger


def test_curves_draws_the_four_curves_on_their_grid():
    curves = ob.analytic_curves()
    ax = plot_curves(curves)
    assert len(ax.lines) == 4
    for line, y in zip(
        ax.lines,
        (curves.detection, curves.centroid_sigma_px, curves.magnitude_sigma, curves.magnitude_bias),
        strict=True,
    ):
        np.testing.assert_array_equal(line.get_xdata(), curves.magx)
        np.testing.assert_array_equal(line.get_ydata(), np.asarray(y))
