"""Commercial star trackers for Fig. 7.8: a small sourced table (``data/commercial_trackers.csv``).

θ_rms² = σ_x² + σ_y² + σ_z² from the reported 1-σ cross-boresight (σ_x = σ_y) and roll (σ_z)
accuracies (§7.3.4). Every row names its source; fields no source gives are empty (NaN here).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from importlib import resources

import numpy as np


@dataclass(frozen=True)
class Tracker:
    """One row: product, manufacturer, D [m], exposure [s], σ_xy, σ_z [arcsec], source, notes."""

    product: str
    manufacturer: str
    diameter: float
    exposure: float
    sigma_xy_arcsec: float
    sigma_z_arcsec: float
    source: str
    notes: str

    @property
    def theta_rms_arcsec(self) -> float:
        """sqrt(2 σ_xy² + σ_z²) [arcsec] (§7.3.4); NaN if either is missing."""
        return float(np.sqrt(2 * self.sigma_xy_arcsec**2 + self.sigma_z_arcsec**2))


def load_trackers() -> list[Tracker]:
    """Rows of the packaged table."""
    text = (resources.files("bound") / "data" / "commercial_trackers.csv").read_text()
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    num = lambda s: float(s) if s.strip() else float("nan")  # noqa: E731
    return [
        Tracker(
            r["product"],
            r["manufacturer"],
            num(r["D_m"]),
            num(r["exposure_s"]),
            num(r["sigma_xy_arcsec"]),
            num(r["sigma_z_arcsec"]),
            r["source"],
            r["notes"],
        )
        for r in csv.DictReader(lines)
    ]
