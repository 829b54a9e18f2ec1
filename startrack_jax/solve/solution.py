"""``Solution``: what solving one frame returns, its sky angles, WCS and FITS header.

Angles: RA/Dec [deg, ICRS] of the image centre (the ray of the principal point, the
boresight). Roll [deg, 0–360) is tetra3/cedar-solve's: with A the attitude (rows = tracker
x, y, z axes in the catalogue frame, ``projection``'s tracker frame), roll = atan2(−A₀₂, −A₁₂),
i.e. the angle whose cosine is the celestial-pole (z) component of the image's up direction
(decreasing row) and whose sine is that of its left direction. The quaternion is scipy's
convention (x, y, z, w: scalar last) of the rotation taking catalogue vectors to the tracker
frame (t = A r).

WCS: TAN with CRPIX at the principal point (FITS 1-based: ours + 1) and the CD matrix of the
pinhole; with distortion TAN-SIP, whose A/B polynomials are *exactly* the radial model
(``projection``: SIP maps measured to ideal pixels, as ours does):
A = (k₁/f²)(x³ + x y²) + (k₂/f⁴)(x⁵ + 2x³y² + x y⁴), B likewise with x ↔ y.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

SOLVED, NOT_SOLVED, MIRROR_IMAGE = "solved", "not_solved", "mirror_image"


# the fields of ``Solution.summary`` after file and status (the CLI's JSON line)
SUMMARY_KEYS = (
    "ra_deg",
    "dec_deg",
    "roll_deg",
    "fov_deg",
    "n_matches",
    "false_match_probability",
    "rmse_arcsec",
    "time_s",
)


@dataclass(frozen=True)
class Solution:
    """The outcome of solving one frame (module docstring for the conventions).

    ``status``: "solved", "not_solved" or "mirror_image" (the stars match the sky only with
    the handedness reversed: a flipped readout or a mirror; no attitude is returned for it).
    Everything but ``status``, ``n_extracted``, ``timings`` and ``reason`` is None unless
    solved. ``matched_*``: per matched star, catalogue id (HIP), its index in the extracted
    star list (brightest first), centroid (x, y) [px],
    residuals (x, y) [″] along the tracker axes. ``timings``: seconds per stage.
    """

    status: str
    width: int
    height: int
    n_extracted: int
    reason: str = ""
    ra_deg: float | None = None
    dec_deg: float | None = None
    roll_deg: float | None = None
    attitude: np.ndarray | None = None
    fov_deg: float | None = None
    focal_px: float | None = None
    k1: float | None = None
    k2: float | None = None
    n_matches: int | None = None
    false_match_probability: float | None = None
    rmse_arcsec: float | None = None
    rmse_xy_arcsec: tuple[float, float] | None = None
    matched_ids: np.ndarray | None = None
    matched_index: np.ndarray | None = None
    matched_xy: np.ndarray | None = None
    matched_residuals_arcsec: np.ndarray | None = None
    time_s: float | None = None
    timings: dict = field(default_factory=dict)

    @property
    def solved(self) -> bool:
        return self.status == SOLVED

    @property
    def quaternion(self) -> np.ndarray | None:
        """(x, y, z, w) of t = A r (scipy's ``Rotation.from_matrix(A).as_quat()``)."""
        if self.attitude is None:
            return None
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(self.attitude).as_quat()

    def summary(self, file: str) -> dict:
        """The CLI's JSON line: file, status, ra_deg, dec_deg, roll_deg, fov_deg, n_matches,
        false_match_probability, rmse_arcsec, time_s (None where not solved)."""
        out = {"file": file, "status": self.status}
        out.update({k: (getattr(self, k) if self.solved else None) for k in SUMMARY_KEYS})
        return out

    def to_dict(self) -> dict:
        """Every field, arrays as lists (JSON-ready)."""
        d = asdict(self)
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}

    def wcs(self):
        """``astropy.wcs.WCS`` of the solution (module docstring); ValueError unless solved."""
        from astropy.wcs import WCS

        if not self.solved:
            raise ValueError(f"no WCS for a frame that is {self.status}")
        a = np.asarray(self.attitude)
        b = a[2]
        ra = math.radians(self.ra_deg)
        east = np.array([-math.sin(ra), math.cos(ra), 0.0])
        north = np.cross(b, east)
        e_t, n_t = a @ east, a @ north  # sky axes in the tracker frame
        f = self.focal_px
        cd = np.degrees(np.array([[e_t[0], e_t[1]], [n_t[0], n_t[1]]])) / f
        cx, cy = (self.width - 1) / 2, (self.height - 1) / 2
        w = WCS(naxis=2)
        distorted = bool(self.k1) or bool(self.k2)
        w.wcs.ctype = ["RA---TAN-SIP", "DEC--TAN-SIP"] if distorted else ["RA---TAN", "DEC--TAN"]
        w.wcs.crpix = [cx + 1, cy + 1]
        w.wcs.crval = [self.ra_deg, self.dec_deg]
        w.wcs.cd = cd
        w.wcs.radesys = "ICRS"
        w.pixel_shape = (self.width, self.height)
        if distorted:
            from astropy.wcs import Sip

            order = 5 if self.k2 else 3
            ca, cb = np.zeros((order + 1, order + 1)), np.zeros((order + 1, order + 1))
            c1, c2 = self.k1 / f**2, (self.k2 or 0.0) / f**4
            ca[3, 0] = ca[1, 2] = c1
            cb[0, 3] = cb[2, 1] = c1
            if self.k2:
                ca[5, 0], ca[3, 2], ca[1, 4] = c2, 2 * c2, c2
                cb[0, 5], cb[2, 3], cb[4, 1] = c2, 2 * c2, c2
            w.sip = Sip(ca, cb, None, None, w.wcs.crpix)
        w.wcs.set()
        return w

    def fits_header(self):
        """FITS header of ``wcs()`` (with SIP keywords when distorted)."""
        return self.wcs().to_header(relax=True)


def sky_angles(attitude: np.ndarray) -> tuple[float, float, float]:
    """(RA, Dec, roll) [deg] of an attitude (module docstring)."""
    a = np.asarray(attitude)
    b = a[2]
    ra = math.degrees(math.atan2(b[1], b[0])) % 360.0
    dec = math.degrees(math.asin(max(-1.0, min(1.0, b[2]))))
    roll = math.degrees(math.atan2(-a[0, 2], -a[1, 2])) % 360.0
    return ra, dec, roll


__all__ = ["MIRROR_IMAGE", "NOT_SOLVED", "SOLVED", "Solution", "sky_angles"]
