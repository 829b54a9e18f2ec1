"""Figures as functions: each ``plot_*`` draws on the ``ax`` it is given and returns it.

With ``ax=None`` a new ``matplotlib.figure.Figure`` is made (not through pyplot: no global
figure state is touched, nothing is shown; Jupyter displays the returned axes' figure as
``ax.figure``). The runners and the notebooks draw through these; matplotlib is imported only
when one is called.

* ``plot_error_histogram`` — attitude errors of identified scenes (Monte Carlo histogram).
* ``plot_sky_map`` — a value over the sky, Mollweide projection (the bound's sky map, Fig. 7.9).
* ``plot_scene`` — one simulated scene in the tracker's tangent plane.
* ``plot_curves`` — the observation-model curves (Figs 4.6–4.9).
"""

from __future__ import annotations

import numpy as np

from .observation_curves import ObservationCurves


def _axes(ax, projection: str | None = None, figsize=(7, 4)):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    return Figure(figsize=figsize).add_subplot(111, projection=projection)


def plot_error_histogram(
    histogram: np.ndarray, edges_arcsec: np.ndarray, ax=None, *, marks_deg=(1, 30)
):
    """Identified scenes per attitude-error bin, log–log, with the 1° and 30° lines.

    Args:
        histogram: counts per bin ``(K,)``; bin 0 ([0, 0.1″), empty in practice) is not drawn,
            and an empty bin is drawn at 0.5 so that the log axis keeps it.
        edges_arcsec: bin edges ``(K + 1,)`` [″].
        ax: axes to draw on (module docstring).
        marks_deg: vertical lines at these errors [deg].
    """
    ax = _axes(ax)
    histogram, edges = np.asarray(histogram), np.asarray(edges_arcsec)
    ax.stairs(np.maximum(histogram[1:], 0.5), edges[1:], baseline=0.5)
    top = max(int(histogram.max(initial=0)), 1)
    for deg in marks_deg:
        ax.axvline(deg * 3600, color="r", ls="--", lw=1)
        ax.text(deg * 3600, top, f" {deg}°", color="r", va="top")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="attitude error (Eq. 4.8) [arcsec]",
        ylabel="identified scenes per bin",
    )
    return ax


def plot_sky_map(
    ra: np.ndarray, dec: np.ndarray, values: np.ndarray, ax=None, *, label="", size=12.0
):
    """``values`` at the sky positions (``ra``, ``dec``) [rad], Mollweide, in the sky's own
    orientation: right ascension increases to the left, 0h at the centre, hour labels, with a
    grid and a colour bar labelled ``label``.

    ``ax`` must be a Mollweide axes when given; ``size`` is the marker area [pt²].
    """
    ax = _axes(ax, "mollweide", (8, 4.5))
    lon = -(np.mod(np.asarray(ra, np.float64) + np.pi, 2 * np.pi) - np.pi)
    points = ax.scatter(lon, dec, c=values, s=size)
    ax.set_xticks(np.deg2rad(np.arange(-150, 151, 30)))
    ax.set_xticklabels([f"{int(np.mod(-d, 360) // 15)}h" for d in range(-150, 151, 30)])
    ax.grid(True)
    ax.figure.colorbar(points, ax=ax, orientation="horizontal", pad=0.08, shrink=0.6, label=label)
    return ax


def plot_scene(vectors: np.ndarray, magnitudes: np.ndarray, mask: np.ndarray, ax=None):
    """One scene's stars in the tangent plane of the boresight (+z): x/z, y/z in degrees of
    arc (gnomonic), brighter stars larger.

    Args:
        vectors: tracker-frame unit vectors ``(n, 3)``.
        magnitudes: observed magnitudes ``(n,)``.
        mask: which entries are stars ``(n,)``.
    """
    ax = _axes(ax, figsize=(5, 5))
    v = np.asarray(vectors, np.float64)[np.asarray(mask, bool)]
    m = np.asarray(magnitudes, np.float64)[np.asarray(mask, bool)]
    x, y = np.degrees(v[:, 0] / v[:, 2]), np.degrees(v[:, 1] / v[:, 2])
    ax.scatter(x, y, s=8 * 2.0 ** (6.0 - np.clip(m, 0.0, 9.0)), c="k")
    ax.set(aspect="equal", xlabel="x / z [deg]", ylabel="y / z [deg]")
    return ax


def plot_curves(curves: ObservationCurves, ax=None):
    """Detection probability, centroid σ [px], magnitude σ and bias [mag] against magx on a
    shared axis (Figs 4.6–4.9), one line each, labelled."""
    ax = _axes(ax)
    x = curves.magx
    for y, label in (
        (curves.detection, "detection probability (Fig. 4.9)"),
        (curves.centroid_sigma_px, "centroid σ [px] (Fig. 4.6)"),
        (curves.magnitude_sigma, "magnitude σ [mag] (Fig. 4.7)"),
        (curves.magnitude_bias, "magnitude bias [mag] (Fig. 4.8)"),
    ):
        ax.plot(x, np.asarray(y), label=label)
    ax.set(xlabel="magx = m − m_offset [mag]")
    ax.legend(fontsize=8)
    return ax


__all__ = ["plot_curves", "plot_error_histogram", "plot_scene", "plot_sky_map"]
