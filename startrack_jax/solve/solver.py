"""Solving real frames end to end (thesis Fig. 2.1): image → stars → identification →
verification → refinement → attitude, WCS.

1. **Extraction** (``extraction``): stars of the frame, brightest first.
2. **Identification** (``triangles``): kernels of the ``n_kernel_stars`` brightest in EPS order
   (§5.3.2, ``starid.kernel_sequence``); each kernel's catalogue triads for a focal length in
   the FOV band (scale-free, no uniqueness required: verification decides).
3. **Verification** (``verification``): every triad hypothesis of a kernel at once (vmapped):
   attitude by Wahba on the triad, the ``n_verify_stars`` brightest extracted stars matched
   within ``match_radius_px``, false-match probability with T = hypotheses tried so far.
4. **Refinement** (``refinement``): the best hypothesis below ``candidate_probability`` is
   refined on its matches (attitude, focal length, k₁), re-matched within
   ``final_radius_px`` and refined again; its final false-match probability (T = all
   hypotheses tried) must be below ``threshold`` (default 1e-9) to be returned.
5. **Mirror test**: if nothing is accepted, the same search on the frame flipped left–right;
   an accepted flip means a mirror-image frame (status "mirror_image", no attitude).

A frame is "not_solved" when no hypothesis passes: a wrong answer is worse than none.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import jax.numpy as jnp
import numpy as np

from ..attitude import estimate_attitude
from ..projection import CameraGeometry, pixel_to_vector
from ..starid.kernels import kernel_sequence
from .database import SolverDatabase
from .extraction import ExtractedStars, extract_real_stars, thesis_stars
from .refinement import pad, refine
from .solution import MIRROR_IMAGE, NOT_SOLVED, SOLVED, Solution, sky_angles
from .triangles import confirm, triangle_candidates
from .verification import near_catalogue, verify_attitude, verify_triangles

N_PAD = 64  # extracted stars per verification call (fixed shape: one compilation)
N_REFINE = 128  # matched stars per refinement call
MIN_TRIAD_BUCKET = 4  # triad hypotheses per verification call: powers of two from 4
N_CONFIRM = 16  # brightest extracted stars tried as a triad's confirming fourth star
NEAR_FACTOR = 4  # cone stars preselected per catalogue star matched (image ≥ 1/4 of the cone)
CONE_MARGIN = 1.1  # the cone holds the image even with ≲ 10 % distortion


@dataclass(frozen=True)
class SolverConfig:
    """Settings of ``solve_stars``/``solve_image`` (module docstring for the steps).

    Attributes:
        n_kernel_stars: brightest extracted stars kernels are made of.
        max_kernels: kernels tried before giving up.
        n_verify_stars: brightest extracted stars matched in verification (≤ 64).
        n_catalogue: catalogue stars (brightest inside the image) matched against.
        tolerance_px: δθ of the triad step [px at the hypothesis' focal length].
        match_radius_px, final_radius_px: match radii before and after refinement [px].
        candidate_probability: a hypothesis below this is refined.
        threshold: acceptance: final false-match probability below this.
        fit_k2: fit k₂ as well as k₁. mirror_test: run step 5.
    """

    n_kernel_stars: int = 10
    max_kernels: int = 120
    n_verify_stars: int = 64
    n_catalogue: int = 128
    tolerance_px: float = 2.0
    match_radius_px: float = 3.0
    final_radius_px: float = 1.5
    candidate_probability: float = 1e-3
    threshold: float = 1e-9
    fit_k2: bool = False
    mirror_test: bool = True

    def __post_init__(self) -> None:
        for name in ("tolerance_px", "match_radius_px", "final_radius_px"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("candidate_probability", "threshold"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise ValueError(f"{name} must be in (0, 1], got {v!r}")
        if not 3 <= self.n_kernel_stars <= 64 or not 1 <= self.max_kernels:
            raise ValueError("need 3 <= n_kernel_stars <= 64 and max_kernels >= 1")
        if not 4 <= self.n_verify_stars <= N_PAD or self.n_catalogue < 4:
            raise ValueError(f"need 4 <= n_verify_stars <= {N_PAD} and n_catalogue >= 4")


@dataclass
class _Best:
    probability: float
    focal_px: float
    attitude: np.ndarray
    match: np.ndarray


def _bucket(n: int) -> int:
    return max(MIN_TRIAD_BUCKET, 1 << (n - 1).bit_length())


def _cone(width: int, height: int, focal_px: float) -> float:
    """Half-angle [rad] of a cone around the boresight that holds the whole image."""
    return math.atan(math.hypot(width, height) / 2 / focal_px) * CONE_MARGIN


def _padded(xy: np.ndarray, n: int) -> tuple[jnp.ndarray, jnp.ndarray]:
    xy_pad = np.zeros((N_PAD, 2))
    xy_pad[:n] = xy[:n]
    return jnp.asarray(xy_pad), jnp.arange(N_PAD) < n


def _search(
    db: SolverDatabase,
    xy: np.ndarray,
    kernel,
    width: int,
    height: int,
    f_lo: float,
    f_hi: float,
    cfg: SolverConfig,
    trials: int,
) -> tuple[_Best | None, int]:
    """Steps 2–3 for one kernel in one FOV band: the best hypothesis if it is below
    ``candidate_probability``, and the updated hypothesis count."""
    n = min(len(xy), cfg.n_verify_stars)
    p = xy - np.array([(width - 1) / 2, (height - 1) / 2])
    f_mid = math.sqrt(f_lo * f_hi)
    tol = cfg.tolerance_px / f_mid
    tri = triangle_candidates(db, p, tuple(int(k) for k in kernel), f_lo, f_hi, tol)
    trials += len(tri)
    ok = np.flatnonzero(confirm(db, p, tri, np.arange(min(len(xy), N_CONFIRM)), tol))
    if len(ok) == 0:
        return None, trials
    focal = tri.focal_px[ok]
    obs = np.asarray(tri.obs)
    rays = np.stack(
        [np.asarray(pixel_to_vector(CameraGeometry(width, height, f), xy[obs])) for f in focal]
    )
    cat = np.stack([db.vectors[tri.I[ok]], db.vectors[tri.J[ok]], db.vectors[tri.K[ok]]], axis=1)
    att = estimate_attitude(rays, cat)
    size = _bucket(len(ok))
    att_p = np.tile(np.eye(3), (size, 1, 1))
    att_p[: len(ok)] = att
    f_p = np.full(size, f_mid)
    f_p[: len(ok)] = focal
    vec, rows = near_catalogue(
        db.verify_vectors, att_p[:, 2], _cone(width, height, f_mid), NEAR_FACTOR * cfg.n_catalogue
    )
    xy_pad, mask = _padded(xy, n)
    res = verify_triangles(
        xy_pad,
        mask,
        jnp.asarray(obs),
        jnp.asarray(att_p),
        jnp.asarray(f_p),
        jnp.asarray(vec),
        jnp.asarray(rows),
        jnp.float64(cfg.match_radius_px),
        jnp.float64(trials),
        width=width,
        height=height,
        n_catalogue=cfg.n_catalogue,
    )
    prob = np.asarray(res.probability)[: len(ok)]
    best = int(np.argmin(prob))
    if prob[best] < cfg.candidate_probability:
        return _Best(
            float(prob[best]), float(focal[best]), att[best], np.asarray(res.match[best])
        ), trials
    return None, trials


def _refine(
    db: SolverDatabase,
    xy: np.ndarray,
    saturated: np.ndarray,
    width: int,
    height: int,
    best: _Best,
    cfg: SolverConfig,
    trials: int,
):
    """Step 4: refine, re-match, refine; returns (refined, final match, matches) or None."""
    n = min(len(xy), cfg.n_verify_stars)
    xy_pad, mask = _padded(xy, n)
    match = best.match[:n]
    att, focal = best.attitude, best.focal_px
    out = fm = None
    for _ in range(2):
        use = np.flatnonzero(match >= 0)
        if len(use) < 4:
            return None
        weights = np.where(saturated[use], 0.25, 1.0)
        pxy, pv, pw = pad(N_REFINE, xy[use], db.verify_vectors[match[use]], weights)
        out = refine(
            jnp.asarray(att),
            jnp.float64(focal),
            jnp.asarray(pxy),
            jnp.asarray(pv),
            jnp.asarray(pw),
            width=width,
            height=height,
            fit_k2=cfg.fit_k2,
        )
        att, focal = np.asarray(out.attitude), float(out.focal_px)
        vec, rows = near_catalogue(
            db.verify_vectors, att[2:3], _cone(width, height, focal), NEAR_FACTOR * cfg.n_catalogue
        )
        fm = verify_attitude(
            xy_pad,
            mask,
            out.attitude,
            out.focal_px,
            out.k1,
            out.k2,
            jnp.asarray(vec[0]),
            jnp.asarray(rows[0]),
            jnp.float64(cfg.final_radius_px),
            jnp.float64(trials),
            width=width,
            height=height,
            n_catalogue=cfg.n_catalogue,
        )
        match = np.asarray(fm.match)[:n]
    return out, fm, match


def _attempt(dbs, stars: ExtractedStars, width: int, height: int, bands, cfg: SolverConfig):
    """Kernels in EPS order, each tried in every FOV band, until one is accepted."""
    trials, timings = 0, {"identification_verification": 0.0, "refinement": 0.0}
    xy = stars.xy
    n_k = min(len(xy), cfg.n_kernel_stars)
    if n_k < 3:
        return None, None, None, None, trials, timings
    for count, kernel in enumerate(kernel_sequence("EPS", n_k)):
        if count >= cfg.max_kernels:
            break
        for db, (f_lo, f_hi) in zip(dbs, bands):
            t0 = time.perf_counter()
            best, trials = _search(db, xy, kernel, width, height, f_lo, f_hi, cfg, trials)
            timings["identification_verification"] += time.perf_counter() - t0
            if best is None:
                continue
            t0 = time.perf_counter()
            done = _refine(db, xy, stars.saturated, width, height, best, cfg, max(trials, 1))
            timings["refinement"] += time.perf_counter() - t0
            if done is None:
                continue
            out, fm, match = done
            f = float(out.focal_px)
            if float(fm.probability) < cfg.threshold and f_lo * 0.99 <= f <= f_hi * 1.01:
                return db, out, fm, match, trials, timings
    return None, None, None, None, trials, timings


def focal_band(fov_lo_deg: float, fov_hi_deg: float, width: int) -> tuple[float, float]:
    """Focal lengths [px] of horizontal FOVs: (f for fov_hi, f for fov_lo)."""
    f = lambda fov: width / 2 / math.tan(math.radians(fov) / 2)  # noqa: E731
    return f(fov_hi_deg), f(fov_lo_deg)


def solve_stars(
    stars: ExtractedStars,
    width: int,
    height: int,
    databases: list[SolverDatabase],
    config: SolverConfig = SolverConfig(),
) -> Solution:
    """Steps 2–5 (module docstring) on extracted stars, over the FOV bands of ``databases``
    (each searched for focal lengths of its own ``fov_lo_deg … fov_hi_deg``)."""
    t_start = time.perf_counter()
    bands = [focal_band(db.fov_lo_deg, db.fov_hi_deg, width) for db in databases]
    db, out, fm, match, trials, timings = _attempt(databases, stars, width, height, bands, config)
    if db is None:
        status, reason = NOT_SOLVED, "no hypothesis passed verification"
        if config.mirror_test and len(stars) >= 3:
            flipped = replace(stars, x=(width - 1) - stars.x)
            mdb, *_ = _attempt(databases, flipped, width, height, bands, config)
            if mdb is not None:
                status, reason = (
                    MIRROR_IMAGE,
                    (
                        "the stars match the sky only mirrored "
                        "left-right (flipped readout or a mirror)"
                    ),
                )
        return Solution(status, width, height, len(stars), reason=reason, timings=timings)
    n = min(len(stars), config.n_verify_stars)
    use = np.flatnonzero(match >= 0)
    ra, dec, roll = sky_angles(np.asarray(out.attitude))
    f = float(out.focal_px)
    # residuals of the final matches at the final geometry
    att = np.asarray(out.attitude)
    g = CameraGeometry(width, height, f, k1=float(out.k1), k2=float(out.k2))
    t = np.asarray(pixel_to_vector(g, stars.xy[:n][use]))
    pred = db.verify_vectors[match[use]] @ att.T
    res = np.degrees(t[:, :2] - pred[:, :2]) * 3600
    rmse_xy = np.sqrt(np.mean(res**2, axis=0))
    return Solution(
        SOLVED,
        width,
        height,
        len(stars),
        ra_deg=ra,
        dec_deg=dec,
        roll_deg=roll,
        attitude=att,
        fov_deg=math.degrees(2 * math.atan(width / 2 / f)),
        focal_px=f,
        k1=float(out.k1),
        k2=float(out.k2),
        n_matches=len(use),
        false_match_probability=float(fm.probability),
        rmse_arcsec=float(np.sqrt(np.sum(rmse_xy**2))),
        rmse_xy_arcsec=(float(rmse_xy[0]), float(rmse_xy[1])),
        matched_ids=db.verify_ids[match[use]],
        matched_index=use,
        matched_xy=stars.xy[:n][use],
        matched_residuals_arcsec=res,
        time_s=time.perf_counter() - t_start,
        timings=timings,
    )


def solve_image(
    image: np.ndarray,
    databases: list[SolverDatabase],
    config: SolverConfig = SolverConfig(),
    saturation: float = np.inf,
    extractor: str = "mesh",
) -> Solution:
    """Extraction then ``solve_stars``; ``time_s`` and ``timings`` include the extraction.

    ``extractor``: "mesh" (``extract_real_stars``, for real frames) or "thesis" (§3.6.3,
    ``thesis_stars``: one flat background)."""
    if extractor not in ("mesh", "thesis"):
        raise ValueError(f"extractor must be 'mesh' or 'thesis', not {extractor!r}")
    t0 = time.perf_counter()
    extract = extract_real_stars if extractor == "mesh" else thesis_stars
    stars = extract(image, saturation)
    t_extract = time.perf_counter() - t0
    h, w = np.shape(image)
    sol = solve_stars(stars, w, h, databases, config)
    timings = {"extraction": t_extract, **sol.timings}
    return replace(sol, timings=timings, time_s=time.perf_counter() - t0 if sol.solved else None)


__all__ = ["SolverConfig", "focal_band", "solve_image", "solve_stars"]
