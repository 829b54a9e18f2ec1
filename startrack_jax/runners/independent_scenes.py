"""Identification on scenes from an independent generator (issue 11; not in the thesis).

Every other identification experiment draws its scenes with this project's simulator
(``observe.simulate``), so a flaw shared by the simulator and the identifier (a convention, a
projection, an ordering) could hide in their agreement. ``pinhole_scenes`` makes scenes with
none of that code: numpy and scipy only, the way issue 11's own measurements were made.

The sky is the identification catalogue itself (``PairDatabase`` rows: unit vectors and
magnitudes), so every star seen has a true identity and there is nothing fainter. Scene i:

1. an attitude uniform over rotations: A = ``Rotation.from_quat(q).as_matrix()`` for q, four
   standard normals (a uniform direction on the 3-sphere); rows of A are the tracker axes in
   the catalogue frame, so a star r is seen at b = A r;
2. the stars inside the square field of full width ``fov_deg`` of a pinhole camera looking
   along +z (b_z > 0, |b_x / b_z| and |b_y / b_z| ≤ tan(fov/2)), the ``n_brightest`` brightest by
   catalogue magnitude, brightest first (ties by row);
3. each direction turned by centroid noise: b ← normalise(b + σ (g₁ e₁ + g₂ e₂)), g standard
   normals, e₁ = normalise(b × ŷ), e₂ = b × e₁ (an orthonormal basis of the tangent plane at
   b; the field never reaches ±ŷ), σ = ``sigma_arcsec`` per axis;
4. magnitudes exact (the catalogue's), colours unknown (NaN: the colour filters pass them, as for
   a monochrome tracker).

All of scene i's random numbers come from ``numpy.random.default_rng((seed, i))`` alone, so a
scene never depends on the chunk it was made in. Scoring is written here too, with scipy: a
wrong star is an id that is not the star's row; the attitude error is the angle of the
rotation A_est A_trueᵀ (``Rotation.magnitude``).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from startrack_jax import observe as ob
from startrack_jax.montecarlo import HIST_EDGES_ARCSEC
from startrack_jax.plots import plot_error_histogram
from startrack_jax.presets import thesis_setup
from startrack_jax.starid import PyramidConfig, Status, identify

from ..results import RunResult


def pinhole_scenes(
    seed: int,
    start: int,
    n: int,
    sky_vectors: np.ndarray,
    sky_magnitudes: np.ndarray,
    fov_deg: float,
    sigma_arcsec: float,
    n_brightest: int,
) -> tuple[ob.Scenes, np.ndarray, np.ndarray]:
    """Scenes ``start`` … ``start + n − 1`` (module docstring).

    Args:
        seed: the run's seed; sky_vectors ``(N, 3)`` unit vectors and sky_magnitudes ``(N,)``:
            the sky (catalogue frame); fov_deg: full width of the square field [deg];
            sigma_arcsec: centroid noise per axis [″]; n_brightest: stars kept per scene.

    Returns:
        (scenes ``(n, n_brightest)``, rows ``(n, n_brightest)`` of the true sky star of every
        entry, −1 where masked, attitudes ``(n, 3, 3)``).
    """
    sky = np.asarray(sky_vectors, np.float64)
    mags = np.asarray(sky_magnitudes, np.float64)
    half = math.tan(math.radians(fov_deg) / 2)
    sigma = math.radians(sigma_arcsec / 3600)
    draws = [np.random.default_rng((seed, i)) for i in range(start, start + n)]
    q = np.array([g.normal(size=4) for g in draws])
    noise = np.array([g.normal(size=(n_brightest, 2)) for g in draws])
    attitudes = Rotation.from_quat(q).as_matrix()
    rows = np.full((n, n_brightest), -1)
    vectors = np.zeros((n, n_brightest, 3))
    order = np.lexsort((np.arange(len(mags)), mags))  # brightest first, ties by row
    ordered = sky[order]
    for s in range(n):
        b = ordered @ attitudes[s].T
        with np.errstate(divide="ignore", invalid="ignore"):
            inside = (b[:, 2] > 0) & (np.abs(b[:, 0] / b[:, 2]) <= half)
            inside &= np.abs(b[:, 1] / b[:, 2]) <= half
        seen = np.flatnonzero(inside)[:n_brightest]
        k = len(seen)
        rows[s, :k] = order[seen]
        e1 = np.cross(b[seen], [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(b[seen], e1)
        turned = b[seen] + sigma * (noise[s, :k, :1] * e1 + noise[s, :k, 1:] * e2)
        vectors[s, :k] = turned / np.linalg.norm(turned, axis=1, keepdims=True)
    mask = rows >= 0
    magnitudes = np.where(mask, mags[np.maximum(rows, 0)], np.nan)
    vectors[~mask] = [0.0, 0.0, 1.0]
    scenes = ob.Scenes(vectors, magnitudes, np.full((n, n_brightest, 2), np.nan), mask)
    return scenes, rows, attitudes


def score_chunk(
    ids: np.ndarray,
    status: np.ndarray,
    attitudes: np.ndarray,
    rows: np.ndarray,
    truth: np.ndarray,
    sky_vectors: np.ndarray,
) -> tuple[dict[str, int], np.ndarray, np.ndarray]:
    """Counts of one chunk (module docstring): ``identify``'s ids ``(B, n)``, status ``(B,)``
    and attitudes ``(B, 3, 3)`` against the true rows ``(B, n)`` and attitudes.

    Returns:
        (counts: scenes, identified, stars (identified), wrong, strict (identified scenes with
        a wrong star), gross (identified, error > 1°); the identified scenes' attitude errors
        [deg]; each wrong star's separation from the catalogue star it was given [″]).
    """
    ok = status == Status.IDENTIFIED
    got, want = ids[ok], rows[ok]
    wrong = (got >= 0) & (got != want)
    given, true = sky_vectors[got[wrong]], sky_vectors[want[wrong]]
    sep = np.arctan2(np.linalg.norm(np.cross(given, true), axis=1), np.sum(given * true, 1))
    error = np.zeros(0)
    if ok.any():
        turn = attitudes[ok] @ truth[ok].transpose(0, 2, 1)  # A_est A_trueᵀ
        error = np.degrees(Rotation.from_matrix(turn).magnitude())
    counts = dict(
        scenes=len(status),
        identified=int(ok.sum()),
        stars=int((got >= 0).sum()),
        wrong=int(wrong.sum()),
        strict=int(wrong.any(axis=1).sum()),
        gross=int((error > 1.0).sum()),
    )
    return counts, error, np.degrees(sep) * 3600


@dataclass(frozen=True)
class IndependentScenes:
    """Attributes:
    n_scenes: scenes. fov_deg: full width of the square field [deg]. sigma_arcsec: centroid
    σ per axis [″]. n_brightest: stars per scene. tolerance_arcsec: δθ [″].
    max_false_match (0: off), mirror_test, position_check: the trust layer
    (``PyramidConfig``'s switches). chunk: scenes per generate/identify call.
    """

    n_scenes: int = 100_000
    fov_deg: float = 25.457
    sigma_arcsec: float = 60.0
    n_brightest: int = 10
    tolerance_arcsec: float = 300.0
    max_false_match: float = 1e-3
    mirror_test: bool = True
    position_check: bool = True
    chunk: int = 10_000

    def __post_init__(self) -> None:
        if not 0 <= self.max_false_match <= 1:
            raise ValueError(f"max_false_match must be in [0, 1], not {self.max_false_match}")
        if not 0 < self.fov_deg < 90:
            raise ValueError(f"fov_deg must be in (0, 90), not {self.fov_deg}")
        if self.n_brightest < 3 or self.chunk < 1 or self.n_scenes < 1:
            raise ValueError("n_brightest must be >= 3, chunk and n_scenes >= 1")


def run_independent_scenes(p: IndependentScenes, seed: int) -> RunResult:
    cfg = dataclasses.replace(
        PyramidConfig.v03(),
        tolerance_arcsec=p.tolerance_arcsec,
        max_false_match=p.max_false_match or None,
        mirror_test=p.mirror_test,
        position_check=p.position_check,
    )
    setup = thesis_setup("magnitude", cfg, tolerance_arcsec=p.tolerance_arcsec)
    db = setup.database
    tot: Counter[str] = Counter()
    worst_error_deg = widest_swap = 0.0
    hist = np.zeros(len(HIST_EDGES_ARCSEC) - 1, np.int64)
    for start in range(0, p.n_scenes, p.chunk):
        n = min(p.chunk, p.n_scenes - start)
        scenes, rows, truth = pinhole_scenes(
            seed, start, n, db.vectors, db.magnitudes, p.fov_deg, p.sigma_arcsec, p.n_brightest
        )
        res = identify(setup.identifier_database, scenes, cfg)
        counts, error, swaps = score_chunk(
            np.asarray(res.ids),
            np.asarray(res.status),
            np.asarray(res.attitudes),
            rows,
            truth,
            db.vectors,
        )
        tot.update(counts)
        worst_error_deg = max(worst_error_deg, float(error.max(initial=0.0)))
        widest_swap = max(widest_swap, float(swaps.max(initial=0.0)))
        hist += np.histogram(error * 3600, HIST_EDGES_ARCSEC)[0]
    s, ident = tot["scenes"], max(tot["identified"], 1)
    q = {
        "scenes": float(s),
        "identification rate": tot["identified"] / s,
        "success rate (identified, attitude error <= 1 deg)": (tot["identified"] - tot["gross"])
        / s,
        "strict misidentification rate (scenes with any wrong star, per identified scene)": tot[
            "strict"
        ]
        / ident,
        "gross misidentifications (attitude error > 1 deg)": float(tot["gross"]),
        "per-star wrong rate (per identified star)": tot["wrong"] / max(tot["stars"], 1),
        "largest attitude error of an identified scene [deg]": worst_error_deg,
        "largest separation of a wrong star's identity from its true star [arcsec]": widest_swap,
    }
    ax = plot_error_histogram(hist, HIST_EDGES_ARCSEC, marks_deg=(1,))
    ax.set(title=f"independent scenes: σ = {p.sigma_arcsec:g}″, {p.n_brightest} brightest, {s}")
    counts = [dict(count=k, value=v) for k, v in tot.items()]
    return RunResult(q, {"counts": counts}, {"attitude_errors": ax.figure})


__all__ = ["IndependentScenes", "pinhole_scenes", "run_independent_scenes", "score_chunk"]
