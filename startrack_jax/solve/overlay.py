"""Overlay figure of a solution: the frame, extracted stars, matched catalogue stars labelled
with their HIP numbers, and residual arrows (magnified)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..projection import CameraGeometry, project
from .solution import Solution

RESIDUAL_MAGNIFICATION = 100.0


def plot_overlay(image: np.ndarray, solution: Solution, databases=(), ax=None):
    """Draw the overlay on ``ax`` (a new figure if None); returns the axes.

    ``databases``: the solver databases, to mark the catalogue stars predicted in the frame
    (their verification stars) as well as the matched ones.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(10, 7.5))
    lo, hi = np.percentile(image, [1, 99.7])
    ax.imshow(image, cmap="gray", vmin=lo, vmax=hi, origin="upper")
    if solution.solved:
        g = CameraGeometry(
            solution.width, solution.height, solution.focal_px, k1=solution.k1, k2=solution.k2
        )
        for db in databases[:1]:
            xy, inside = project(g, solution.attitude, db.verify_vectors)
            xy, inside = np.asarray(xy), np.asarray(inside)
            ax.plot(
                xy[inside, 0],
                xy[inside, 1],
                "o",
                mfc="none",
                mec="tab:blue",
                ms=9,
                alpha=0.6,
                label="catalogue (predicted)",
            )
        mxy = solution.matched_xy
        ax.plot(mxy[:, 0], mxy[:, 1], "+", color="tab:orange", ms=10, label="matched centroid")
        res = solution.matched_residuals_arcsec * RESIDUAL_MAGNIFICATION / 3600
        scale = np.degrees(1 / solution.focal_px)  # deg per px at the centre
        ax.quiver(
            mxy[:, 0],
            mxy[:, 1],
            res[:, 0] / scale,
            res[:, 1] / scale,
            angles="xy",
            scale_units="xy",
            scale=1,
            color="tab:red",
            width=0.002,
            label=f"residual ×{RESIDUAL_MAGNIFICATION:g}",
        )
        for (x, y), hip in zip(mxy, solution.matched_ids):
            ax.annotate(
                f"HIP {hip}",
                (x, y),
                xytext=(6, -6),
                textcoords="offset points",
                color="yellow",
                fontsize=7,
            )
        ax.set_title(
            f"RA {solution.ra_deg:.4f}°  Dec {solution.dec_deg:.4f}°  roll "
            f"{solution.roll_deg:.2f}°  FOV {solution.fov_deg:.3f}°  "
            f"{solution.n_matches} stars  RMSE {solution.rmse_arcsec:.1f}″"
        )
        ax.legend(loc="lower right", fontsize=8)
    else:
        ax.set_title(solution.status)
    ax.set_xlim(-0.5, image.shape[1] - 0.5)
    ax.set_ylim(image.shape[0] - 0.5, -0.5)
    return ax


def save_overlay(image: np.ndarray, solution: Solution, databases, path: str | Path) -> Path:
    """``plot_overlay`` saved as a PNG (written to a temporary name, then renamed)."""
    import os
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    ax = plot_overlay(image, solution, databases)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".overlay-", suffix=".png")
    os.close(fd)
    try:
        ax.figure.savefig(tmp, dpi=110, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(ax.figure)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


__all__ = ["plot_overlay", "save_overlay"]
