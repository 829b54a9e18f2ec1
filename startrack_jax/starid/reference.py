"""The reference Pyramid (thesis ch. 5, Fig. 5.1): plain numpy, one scene at a time — the oracle
a batched identifier must agree with.

Valid entries and non-finite values
-----------------------------------
An entry is *valid* if its mask is True, its three vector components are finite and, when the
magnitude filter is on, its magnitude is finite. An entry with a NaN or ±inf vector (or, with
the magnitude filter on, magnitude) is treated exactly as a masked one: it is not one of the n
observed stars, its id is −1 and it takes no part in any arithmetic, so it cannot change the
statuses, the identities or the attitude of the rest of the scene. With the magnitude filter
off the magnitude is never read, so a non-finite one is harmless. A NaN colour means
"unknown" and passes the colour filter (below); an infinite one fails it. The values held by
masked entries are never read.

Algorithm (n = number of valid observed stars; i, j, k, r index the observed list)
--------------------------------------------------------------------------------
1. n < 3 → ``TOO_FEW_STARS`` (no kernel tried).
2. Kernels (i, j, k) are taken in ``kernel_sequence(config.kernel_kind, n)`` order, at most
   ``max_kernels`` of them (every kernel taken counts as tried, even one rejected at once).
3. Candidate pairs of a side, e.g. i–j with measured separation θ: the catalogue pairs whose
   separation lies in [θ − δθ, θ + δθ] (§5.2.5), i.e. cosines in
   [cos(θ + δθ), cos(θ − δθ)], from the k-vector with outliers purged (§5.3.1.2). An observed
   pair closer than ``min_sep`` is unusable (the database holds no such pair): it has no
   candidates, so a kernel with such a side fails and a star with such a separation to the triad
   cannot be confirmed or identified through it.
4. Triangle identification (§5.2.5, Fig. 5.3): candidate triangles (I, J, K) are assignments
   α→I, β→J, γ→K such that {I, J} matches i–j, {I, K} matches i–k and {J, K} matches j–k.
   The magnitude filter (§5.3.6) and the colour filters (§5.3.7) drop a triangle if any of its
   three stars fails them; with ``mirror_check_all_triads`` (v03, §5.3.4) the mirror test
   (Eq. 5.1: sign of b_i·(b_j × b_k) equal to that of r_I·(r_J × r_K)) drops mirror triangles
   here too. Without it (v01 / original Pyramid), mirror triangles are purged only when n = 3 or
   when more than one candidate triangle is left; a unique candidate with n ≥ 4 is accepted
   unchecked. A triad collinear to rounding (|triple product| < ``COLLINEAR``) has no
   handedness: the mirror test keeps no triangle for it (degenerate geometry → defined result).
5. The triad is unique if exactly one candidate triangle is left. n = 3: unique → the scene is
   ``IDENTIFIED``; none → ``NO_MATCH``; several → ``AMBIGUOUS`` (§5.2.1). n ≥ 4: a kernel with
   none or several triangles is rejected (several: an *ambiguous kernel*), and the next is tried.
6. Confirmation (the pyramid's fourth star, n ≥ 4): the observed stars r ∉ {i, j, k} are tried
   in list order; the candidates of r are the catalogue stars R whose pairs with I, J and K all
   match the separations r–i, r–j, r–k (step 3) and that pass the magnitude filter. The first r
   with exactly one candidate confirms the kernel; if none has, the kernel is rejected.
7. Remaining stars: every other observed star gets its unique candidate as in step 6 (against
   the identified triad), or −1 if it has none or several. A catalogue star claimed by several
   observed stars is withdrawn from all of them except a pyramid star (i, j, k, r) holding it.
   With ``position_check`` (not in the thesis) the candidates of steps 6 and 7 must also lie
   within ``POSITION_FACTOR`` · δθ of the direction A_t R the triad predicts (A_t: the
   Wahba/SVD attitude of the three triad stars; ``near_prediction``) before uniqueness is
   judged: three separations are also met at the crossing reflected through the triad, and
   one such star, degrees from where it is seen, can pull the attitude of step 9 by degrees.
   With ``withhold_confusable`` (not in the thesis) a triad holding a confusable catalogue
   star (``acceptance.confusable_stars``) is not confirmed (next kernel), and a star of steps
   6–7 whose unique candidate is confusable stays −1 (and cannot confirm).
8. Acceptance (not in the thesis; off unless ``max_false_match`` is set): the confirmed
   kernel's false-match probability P (``acceptance``: k stars identified beyond the pyramid's
   3 or 4, of the n − 3 or n − 4 others, T = kernels tried so far, this one included) must be
   below ``max_false_match``; otherwise the kernel is rejected and the next is tried. Every
   identified scene reports its P (1 where not identified). With ``mirror_test`` a kernel is
   also rejected when its identified stars fit the sky only with a reflection,
   det(Σ bᵢ rᵢᵀ) ≤ ``COLLINEAR`` (``proper_match``): separations — all that confirmation and
   the remaining stars test — are blind to handedness, and a near-collinear triad can pass
   Eq. 5.1 by noise, so the handedness of the whole match is checked, not only the triad's.
9. The attitude is the Wahba/SVD solution (``estimate_attitude``) of all identified stars,
   equal weights; rows are tracker axes in the catalogue frame (as ``observe.Truth``).

Outcome when no kernel is accepted: ``REJECTED`` if a confirmed kernel failed acceptance;
otherwise ``GAVE_UP`` if ``max_kernels`` stopped the search before the sequence was exhausted;
otherwise ``AMBIGUOUS`` if at least one tried kernel was ambiguous (step 5), else ``NO_MATCH``.
``OVERFLOW`` is never returned here (it is for the batched identifier's fixed capacities).

Mirror test (``mirror_test``; not in the thesis): a scene that ends neither ``IDENTIFIED`` nor
``TOO_FEW_STARS`` is identified again with every vector's x component negated (its mirror
image); if that is ``IDENTIFIED`` the scene is ``MIRROR_IMAGE`` (no ids, no attitude: a sky
seen only mirrored does not exist, it is a flipped readout or a mirror in the optics), with
the mirrored pass's P. ``n_kernels`` then counts both passes.

Filters: magnitude |m_obs − m_cat| < tol and colour |c_obs − c_cat| < tol (open intervals,
§5.3.6); a NaN (unknown) catalogue value or observed colour passes (an observed magnitude is
finite under the magnitude filter: see "Valid entries"). Magnitudes filter the triad, the
confirmation star and the remaining stars (§5.3.6); colours filter the triad only, as the
thesis states (§5.3.7). Scene colour column c is compared with database colour column c.

Candidate-pair windows are cached per observed pair within a scene (an implementation detail
that does not change any result; the thesis' v01 had no such cache, §5.4.4 e).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..attitude import estimate_attitude
from .acceptance import near_prediction, proper_match, pyramid_false_match, withheld_stars
from .config import ARCSEC, COLLINEAR, PyramidConfig, Status
from .kernels import kernel_sequence
from .kvector import kvector_query
from .pairs import PairDatabase


@dataclass(frozen=True)
class SceneResult:
    """Identification of one scene.

    Attributes:
        ids: catalogue index (row of the database) of every entry of the scene, −1 where not
            identified (and for masked entries), ``(n_entries,)`` int64.
        status: the outcome.
        n_kernels: kernels tried.
        attitude: ``(3, 3)``, rows = tracker axes in the catalogue frame; NaN unless
            ``IDENTIFIED``.
        kernel: scene entries (i, j, k, r) of the confirmed pyramid (r = −1 when n = 3); all
            −1 unless ``IDENTIFIED``.
    """

    ids: np.ndarray
    status: Status
    n_kernels: int
    attitude: np.ndarray
    kernel: tuple[int, int, int, int]
    false_match: float = 1.0


@dataclass(frozen=True)
class ReferenceResults:
    """``identify_reference`` output, stacked over B scenes (fields as ``SceneResult``)."""

    ids: np.ndarray  # (B, n_max)
    status: np.ndarray  # (B,) int (Status values)
    n_kernels: np.ndarray  # (B,)
    attitudes: np.ndarray  # (B, 3, 3)
    kernels: np.ndarray  # (B, 4)
    false_match: np.ndarray  # (B,)


@lru_cache(maxsize=256)
def _sequence(kind: str, n: int) -> np.ndarray:
    seq = np.asarray(kernel_sequence(kind, n), dtype=np.int64)
    seq.setflags(write=False)
    return seq


def handedness(triple):
    """Sign of a triple product b_i·(b_j × b_k) (Eq. 5.1), 0 where |·| < ``COLLINEAR``: such a
    triad is collinear to rounding, its sign an accident of the arithmetic (it differs between
    numpy's and XLA's order of operations), so neither implementation trusts it."""
    return np.where(np.abs(triple) < COLLINEAR, 0.0, np.sign(triple))


def _passes(
    obs: np.ndarray | np.generic, cat: np.ndarray | np.generic, tol: float | None
) -> np.ndarray:
    """Open-interval filter |obs − cat| < tol, NaN passing; broadcast."""
    if tol is None:
        return np.ones(np.broadcast_shapes(np.shape(obs), np.shape(cat)), bool)
    diff = np.abs(obs - cat)
    return ~(diff >= tol)  # NaN: passes


class _Scene:
    """Per-scene state: observed geometry and the cached candidate-pair windows."""

    def __init__(
        self, db: PairDatabase, v: np.ndarray, m: np.ndarray, c: np.ndarray, config: PyramidConfig
    ):
        self.db, self.v, self.m, self.c, self.config = db, v, m, c, config
        cosines = np.clip(v @ v.T, -1.0, 1.0)
        self.theta = np.arccos(cosines)
        min_sep = db.min_sep_deg if config.min_sep_deg is None else config.min_sep_deg
        self.usable = self.theta >= math.radians(min_sep)
        self.delta = config.tolerance_arcsec * ARCSEC
        self._windows: dict[tuple[int, int], np.ndarray] = {}
        self._partners: dict[tuple[int, int, int], np.ndarray] = {}

    def window(self, a: int, b: int) -> np.ndarray:
        """Catalogue pairs matching observed pair a–b, ``(m, 2)`` (empty if unusable)."""
        key = (a, b) if a < b else (b, a)
        w = self._windows.get(key)
        if w is None:
            if self.usable[a, b]:
                t = self.theta[a, b]
                lo = math.cos(min(t + self.delta, math.pi))
                hi = math.cos(max(t - self.delta, 0.0))
                s, e = kvector_query(self.db.kvector, lo, hi)
                w = self.db.pair_indices(s, e)
            else:
                w = np.empty((0, 2), np.int32)
            self._windows[key] = w
        return w

    def partners(self, a: int, b: int, star: int) -> np.ndarray:
        """Catalogue stars paired with catalogue ``star`` among the matches of a–b."""
        key = (min(a, b), max(a, b), star)
        p = self._partners.get(key)
        if p is None:
            w = self.window(a, b)
            # a catalogue pair occurs once, so the partners are distinct
            p = np.concatenate([w[w[:, 0] == star, 1], w[w[:, 1] == star, 0]]).astype(np.int64)
            self._partners[key] = p
        return p

    def triangles(self, i: int, j: int, k: int) -> np.ndarray:
        """Candidate triangles (I, J, K) for kernel (i, j, k) after the magnitude/colour filters
        and, when configured for all triads, the mirror test; ``(T, 3)`` sorted rows."""
        w_ij, w_ik, w_jk = self.window(i, j), self.window(i, k), self.window(j, k)
        if not (len(w_ij) and len(w_ik) and len(w_jk)):
            return np.empty((0, 3), np.int64)
        a1 = np.concatenate([w_ij[:, 0], w_ij[:, 1]]).astype(np.int64)  # α candidates
        b1 = np.concatenate([w_ij[:, 1], w_ij[:, 0]]).astype(np.int64)  # β partner
        a2 = np.concatenate([w_ik[:, 0], w_ik[:, 1]]).astype(np.int64)
        c2 = np.concatenate([w_ik[:, 1], w_ik[:, 0]]).astype(np.int64)  # γ partner
        order = np.argsort(a2, kind="stable")
        a2, c2 = a2[order], c2[order]
        lo = np.searchsorted(a2, a1, "left")
        cnt = np.searchsorted(a2, a1, "right") - lo
        total = int(cnt.sum())
        if total == 0:
            return np.empty((0, 3), np.int64)
        rep = np.repeat(np.arange(len(a1)), cnt)
        first = np.cumsum(cnt) - cnt
        at = np.arange(total) - np.repeat(first, cnt) + np.repeat(lo, cnt)
        big_i, big_j, big_k = a1[rep], b1[rep], c2[at]
        n_cat = self.db.n_stars
        jk = np.concatenate(
            [
                w_jk[:, 0].astype(np.int64) * n_cat + w_jk[:, 1],
                w_jk[:, 1].astype(np.int64) * n_cat + w_jk[:, 0],
            ]
        )
        jk.sort()
        key = big_j * n_cat + big_k
        pos = np.minimum(np.searchsorted(jk, key), len(jk) - 1)
        keep = (big_j != big_k) & (jk[pos] == key)
        tri = np.stack([big_i[keep], big_j[keep], big_k[keep]], axis=1)
        if len(tri) == 0:
            return tri
        tri = self._filter(tri, (i, j, k))
        if self.config.mirror_check_all_triads:
            tri = self.purge_mirrors(tri, (i, j, k))
        return np.unique(tri, axis=0)

    def _filter(self, tri: np.ndarray, obs: tuple[int, int, int]) -> np.ndarray:
        db, cfg = self.db, self.config
        ok = np.ones(len(tri), bool)
        for col, o in enumerate(obs):
            ok &= _passes(self.m[o], db.magnitudes[tri[:, col]], cfg.magnitude_tolerance)
            if cfg.colour_tolerances is not None:
                for c, tol in enumerate(cfg.colour_tolerances):
                    ok &= _passes(self.c[o, c], db.colours[tri[:, col], c], tol)
        return tri[ok]

    def purge_mirrors(self, tri: np.ndarray, obs: tuple[int, int, int]) -> np.ndarray:
        """Drop mirror triangles (Eq. 5.1); a triad collinear to ``COLLINEAR`` has no
        handedness and keeps none."""
        if len(tri) == 0:
            return tri
        b = self.v[list(obs)]
        s_obs = handedness(b[0] @ np.cross(b[1], b[2]))
        r = self.db.vectors[tri]  # (T, 3, 3)
        s_cat = handedness(np.einsum("ti,ti->t", r[:, 0], np.cross(r[:, 1], r[:, 2])))
        return tri[(s_cat == s_obs) & (s_cat != 0)]

    def star_candidates(
        self,
        r: int,
        obs: tuple[int, int, int],
        cat: tuple[int, int, int],
        triad_attitude: np.ndarray | None = None,
    ) -> np.ndarray:
        """Catalogue stars matching observed star r's separations to the identified triad (and,
        given the triad's attitude, lying near the direction it predicts: step 7)."""
        cand = None
        for o, s in zip(obs, cat, strict=True):
            p = self.partners(o, r, s)
            cand = p if cand is None else np.intersect1d(cand, p, assume_unique=True)
            if len(cand) == 0:
                return cand
        ok = _passes(self.m[r], self.db.magnitudes[cand], self.config.magnitude_tolerance)
        if triad_attitude is not None:
            ok &= near_prediction(self.v[r], triad_attitude, self.db.vectors[cand], self.delta)
        return cand[ok]


def valid_entries(vectors, magnitudes, mask, config: PyramidConfig) -> np.ndarray:
    """The entries that count as observed stars (module docstring): masked-in, with a finite
    vector and, when the magnitude filter is on, a finite magnitude; ``(..., n)`` bool."""
    ok = np.asarray(mask, bool) & np.all(np.isfinite(vectors), axis=-1)
    if config.magnitude_tolerance is not None:
        ok &= np.isfinite(magnitudes)
    return ok


def identify_scene(
    database: PairDatabase,
    vectors,
    magnitudes,
    colours=None,
    mask=None,
    config: PyramidConfig = PyramidConfig(),
) -> SceneResult:
    """Identify one scene with the reference Pyramid (module docstring), mirror test included.

    Args:
        database: ``build_database(...)``.
        vectors: tracker-frame unit vectors, ``(n, 3)``.
        magnitudes: observed magnitudes, ``(n,)``.
        colours: observed colour indices, ``(n, k)`` (k = database colour columns) or None.
        mask: True for real entries, ``(n,)``; default all. An entry with a non-finite vector
            (or magnitude, under the magnitude filter) counts as masked (module docstring).
        config: the switches.
    """
    withheld = withheld_stars(database, config)  # once for both passes
    res = _identify_once(database, vectors, magnitudes, colours, mask, config, withheld)
    if not config.mirror_test or res.status in (Status.IDENTIFIED, Status.TOO_FEW_STARS):
        return res
    flipped = np.asarray(vectors, dtype=np.float64) * np.array([-1.0, 1.0, 1.0])
    mirrored = _identify_once(database, flipped, magnitudes, colours, mask, config, withheld)
    tried = res.n_kernels + mirrored.n_kernels
    if mirrored.status == Status.IDENTIFIED:
        return SceneResult(
            res.ids, Status.MIRROR_IMAGE, tried, res.attitude, res.kernel, mirrored.false_match
        )
    return SceneResult(res.ids, res.status, tried, res.attitude, res.kernel, res.false_match)


def _identify_once(
    database: PairDatabase, vectors, magnitudes, colours, mask, config: PyramidConfig, withheld
) -> SceneResult:
    vectors = np.asarray(vectors, dtype=np.float64)
    n_entries = len(vectors)
    magnitudes = np.asarray(magnitudes, dtype=np.float64)
    mask = np.ones(n_entries, bool) if mask is None else np.asarray(mask, dtype=bool)
    valid = np.flatnonzero(valid_entries(vectors, magnitudes, mask, config))
    n, v, m = len(valid), vectors[valid], magnitudes[valid]
    if colours is None:
        c = np.full((n, database.colours.shape[1]), np.nan)
    else:
        c = np.asarray(colours, dtype=np.float64)
        c = (c[:, None] if c.ndim == 1 else c)[valid]
    if config.colour_tolerances is not None and (
        len(config.colour_tolerances) > min(c.shape[1], database.colours.shape[1])
    ):
        raise ValueError(
            f"{len(config.colour_tolerances)} colour tolerances for "
            f"{c.shape[1]} observed and {database.colours.shape[1]} catalogue "
            "colour columns"
        )
    ids = np.full(n_entries, -1, np.int64)
    nan_att = np.full((3, 3), np.nan)
    none = (-1, -1, -1, -1)
    if n < 3:
        return SceneResult(ids, Status.TOO_FEW_STARS, 0, nan_att, none)

    sc = _Scene(database, v, m, c, config)
    seq = _sequence(config.kernel_kind, n)
    limit = len(seq) if config.max_kernels is None else min(config.max_kernels, len(seq))
    saw_ambiguous = saw_rejected = False
    for t in range(limit):
        i, j, k = (int(x) for x in seq[t])
        tri = sc.triangles(i, j, k)
        if not config.mirror_check_all_triads and (n == 3 or len(tri) > 1):
            tri = sc.purge_mirrors(tri, (i, j, k))
        if len(tri) != 1:
            if len(tri) > 1:
                saw_ambiguous = True
                if n == 3:
                    return SceneResult(ids, Status.AMBIGUOUS, t + 1, nan_att, none)
            continue
        cat = tuple(int(x) for x in tri[0])
        if withheld[list(cat)].any():
            continue  # a confusable triad star: next kernel
        local = np.full(n, -1, np.int64)
        local[[i, j, k]] = cat
        r_conf = -1
        if n > 3:
            found = {}
            triad = None
            if config.position_check:
                triad = estimate_attitude(v[[i, j, k]], database.vectors[list(cat)])
            for r in range(n):
                if r in (i, j, k):
                    continue
                cand = sc.star_candidates(r, (i, j, k), cat, triad)
                if len(cand) == 1 and not withheld[cand[0]]:
                    found[r] = int(cand[0])
                    if r_conf < 0:
                        r_conf = r
            if r_conf < 0:
                continue  # not confirmed: next kernel
            for r, s in found.items():
                local[r] = s
            _withdraw_conflicts(local, (i, j, k, r_conf))
        if config.mirror_test and not proper_match(v, database.vectors, local):
            saw_rejected = True
            continue  # step 8: the match as a whole is mirrored
        prob = pyramid_false_match(
            local, n, r_conf >= 0, database.n_stars, config.tolerance_arcsec, t + 1
        )
        if config.max_false_match is not None and not prob < config.max_false_match:
            saw_rejected = True
            continue  # step 8: not accepted, next kernel
        ids[valid] = local
        got = local >= 0
        att = estimate_attitude(v[got], database.vectors[local[got]])
        pyramid = tuple(int(valid[x]) if x >= 0 else -1 for x in (i, j, k, r_conf))
        return SceneResult(ids, Status.IDENTIFIED, t + 1, att, pyramid, prob)
    if saw_rejected:
        status = Status.REJECTED
    elif limit < len(seq):
        status = Status.GAVE_UP
    else:
        status = Status.AMBIGUOUS if saw_ambiguous else Status.NO_MATCH
    return SceneResult(ids, status, limit, nan_att, none)


def _withdraw_conflicts(local: np.ndarray, pyramid: tuple[int, ...]) -> None:
    """A catalogue star claimed by several observed stars stays only with a pyramid star."""
    got = np.flatnonzero(local >= 0)
    values, counts = np.unique(local[got], return_counts=True)
    for s in values[counts > 1]:
        for h in np.flatnonzero(local == s):
            if h not in pyramid:
                local[h] = -1


def identify_reference(
    database: PairDatabase, scenes, config: PyramidConfig = PyramidConfig()
) -> ReferenceResults:
    """``identify_scene`` on every scene of an ``observe.Scenes`` (or anything with vectors
    ``(B, n, 3)``, magnitudes ``(B, n)``, colours ``(B, n, k)`` and mask ``(B, n)``)."""
    vec = np.asarray(scenes.vectors, dtype=np.float64)
    mag = np.asarray(scenes.magnitudes, dtype=np.float64)
    col = np.asarray(scenes.colours, dtype=np.float64)
    mask = np.asarray(scenes.mask, dtype=bool)
    b, n_max = mask.shape
    out = ReferenceResults(
        np.full((b, n_max), -1, np.int64),
        np.zeros(b, np.int64),
        np.zeros(b, np.int64),
        np.full((b, 3, 3), np.nan),
        np.full((b, 4), -1, np.int64),
        np.ones(b),
    )
    for s in range(b):
        r = identify_scene(database, vec[s], mag[s], col[s], mask[s], config)
        out.ids[s], out.status[s], out.n_kernels[s] = r.ids, int(r.status), r.n_kernels
        out.attitudes[s], out.kernels[s], out.false_match[s] = r.attitude, r.kernel, r.false_match
    return out
