"""Scale-free triangle identification: the Pyramid's triad step (§5.2.5) with the focal length
an unknown in a range instead of a known constant.

For a kernel of three extracted stars with pixel positions p (relative to the principal
point) the angle between the rays of two of them at focal length f is

    cos θ(f) = (p_a·p_b + f²) / √((|p_a|² + f²)(|p_b|² + f²)),

decreasing in f. With f only known to lie in [f_lo, f_hi]:

1. the shortest side (a, b) takes every catalogue pair with θ_IJ in
   [θ_ab(f_hi) − δθ, θ_ab(f_lo) + δθ] (one slice of the θ-sorted pair list), in both
   orientations (I, J) and (J, I) (the shortest, because the pairs in the window grow as θ²);
2. each candidate fixes the focal length: f_c solves θ_ab(f_c) = θ_IJ (fixed-point
   f ← f·θ_ab(f)/θ_IJ from the small-angle f = |p_a − p_b|/θ_IJ; it contracts by ~θ², so
   ``FOCAL_ITERATIONS`` steps are exact to rounding for fields below ~40°);
3. at f_c the other two sides are known to δθ·(1 + θ/θ_ab) (f_c inherits the relative error
   δθ/θ_ab of the short side): K must be a neighbour of I with θ_IK within that of θ_ac(f_c)
   (a θ band of I's neighbour table, one ``searchsorted``) and θ_JK within it of θ_bc(f_c);
4. the mirror test (Eq. 5.1): the sign of r_I·(r_J × r_K) must be that of the rays' triple
   product, which for f > 0 is the sign of the pixel triangle's orientation.

The focal length of each surviving triad is re-solved on its longest side; ``confirm`` then
asks for a fourth star (the pyramid's, §5.2.5), and every confirmed (I, J, K, f) is a
hypothesis for verification. Vectorised numpy over all
candidates of a kernel; no candidate is ever dropped for capacity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .database import KEY_STRIDE, SolverDatabase

FOCAL_ITERATIONS = 4


@dataclass(frozen=True)
class Triangles:
    """Candidate triads of one kernel. ``obs``: the kernel's three entries (a, b, c) in the
    order the catalogue stars ``I, J, K`` ``(T,)`` match them; ``focal_px`` ``(T,)``."""

    obs: tuple[int, int, int]
    I: np.ndarray  # noqa: E741
    J: np.ndarray
    K: np.ndarray
    focal_px: np.ndarray

    def __len__(self) -> int:
        return len(self.I)


def ray_angle(pa: np.ndarray, pb: np.ndarray, f: float | np.ndarray) -> float | np.ndarray:
    """θ [rad] between the rays of centred pixel positions ``pa``, ``pb`` (..., 2) at focal
    length ``f`` [px] (module docstring)."""
    f2 = f * f
    num = pa[..., 0] * pb[..., 0] + pa[..., 1] * pb[..., 1] + f2
    den = np.sqrt(
        (pa[..., 0] ** 2 + pa[..., 1] ** 2 + f2) * (pb[..., 0] ** 2 + pb[..., 1] ** 2 + f2)
    )
    return np.arccos(np.clip(num / den, -1.0, 1.0))


def _orientation(p: np.ndarray) -> float:
    """Sign of the 2-D cross product (p_b − p_a) × (p_c − p_a)."""
    (xa, ya), (xb, yb), (xc, yc) = p
    return float(np.sign((xb - xa) * (yc - ya) - (yb - ya) * (xc - xa)))


def _focal(pa, pb, theta, f):
    """Fixed-point solution of θ_ab(f) = θ (module docstring, step 2), from ``f``."""
    for _ in range(FOCAL_ITERATIONS):
        f = f * ray_angle(pa, pb, f) / theta
    return f


def _band(db: SolverDatabase, star: np.ndarray, theta: np.ndarray, half_width: np.ndarray):
    """[first, stop) of each ``star``'s neighbours with |θ_nbr − θ| < half_width."""
    key = star * KEY_STRIDE + theta
    return (
        np.searchsorted(db.nbr_key, key - half_width),
        np.searchsorted(db.nbr_key, key + half_width),
    )


def _expand(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ragged ranges [first, first + count) flattened: (owner of each entry, entry)."""
    total = int(count.sum())
    owner = np.repeat(np.arange(len(count)), count)
    offset = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    return owner, np.repeat(first, count) + offset


def _arc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.einsum("ij,ij->i", u, v), -1.0, 1.0))


def triangle_candidates(
    db: SolverDatabase,
    p: np.ndarray,
    kernel: tuple[int, int, int],
    f_lo: float,
    f_hi: float,
    tolerance_rad: float,
) -> Triangles:
    """Candidate catalogue triads for the kernel ``kernel`` of centred positions ``p`` (n, 2).

    The window is taken on the *shortest* side (a, b) (fewest catalogue pairs: their number
    grows as θ²); its focal length has a relative error up to δθ/θ_ab, so the other sides are
    tested with δθ·(1 + θ/θ_ab). The focal length of a surviving triad is then re-solved on its
    longest side (smallest relative error).
    """
    trio = list(kernel)
    d = [np.hypot(*(p[trio[u]] - p[trio[v]])) for u, v in ((0, 1), (0, 2), (1, 2))]
    a, b, c = [(0, 1, 2), (0, 2, 1), (1, 2, 0)][int(np.argmin(d))]
    a, b, c = trio[a], trio[b], trio[c]
    pa, pb, pc = p[a], p[b], p[c]
    sign = _orientation(np.stack([pa, pb, pc]))
    empty = Triangles((a, b, c), *(np.zeros(0, np.int64),) * 3, np.zeros(0))
    if sign == 0:
        return empty
    lo = ray_angle(pa, pb, np.float64(f_hi)) - tolerance_rad
    hi = ray_angle(pa, pb, np.float64(f_lo)) + tolerance_rad
    s, e = np.searchsorted(db.pair_theta, [lo, hi])
    if e <= s:
        return empty
    big_i = np.concatenate([db.pair_i[s:e], db.pair_j[s:e]]).astype(np.int64)
    big_j = np.concatenate([db.pair_j[s:e], db.pair_i[s:e]]).astype(np.int64)
    theta = np.concatenate([db.pair_theta[s:e], db.pair_theta[s:e]])
    f = _focal(pa, pb, theta, np.hypot(*(pa - pb)) / theta)
    keep = (f >= f_lo * (1 - 1e-9)) & (f <= f_hi * (1 + 1e-9))
    big_i, big_j, theta, f = big_i[keep], big_j[keep], theta[keep], f[keep]
    t_ac, t_bc = ray_angle(pa, pc, f), ray_angle(pb, pc, f)
    first, stop = _band(db, big_i, t_ac, tolerance_rad * (1 + t_ac / theta))
    cand, entry = _expand(first, stop - first)
    if len(cand) == 0:
        return empty
    big_k = db.nbr_star[entry].astype(np.int64)
    vi, vj, vk = db.vectors[big_i[cand]], db.vectors[big_j[cand]], db.vectors[big_k]
    t_jk = _arc(vj, vk)
    ok = (big_k != big_j[cand]) & (
        np.abs(t_jk - t_bc[cand]) < tolerance_rad * (1 + t_bc[cand] / theta[cand])
    )
    ok &= np.sign(np.einsum("ij,ij->i", vi, np.cross(vj, vk))) == sign
    cand, big_k = cand[ok], big_k[ok]
    if len(cand) == 0:
        return empty
    # re-solve f on the triad's longest side
    vi, vj, vk = db.vectors[big_i[cand]], db.vectors[big_j[cand]], db.vectors[big_k]
    sides = np.stack([theta[cand], _arc(vi, vk), _arc(vj, vk)], axis=1)
    obs = [(pa, pb), (pa, pc), (pb, pc)][
        int(np.argmax(d_obs := [np.hypot(*(pa - pb)), np.hypot(*(pa - pc)), np.hypot(*(pb - pc))]))
    ]
    longest = sides[:, int(np.argmax(d_obs))]
    f_tri = _focal(obs[0], obs[1], longest, f[cand])
    return Triangles((a, b, c), big_i[cand], big_j[cand], big_k, f_tri)


def confirm(
    db: SolverDatabase, p: np.ndarray, tri: Triangles, others: np.ndarray, tolerance_rad: float
) -> np.ndarray:
    """Pyramid's confirmation (§5.2.5 step 4) of each triad: True where at least one of the
    extracted stars ``others`` has a catalogue star D with θ_ID, θ_JD, θ_KD all within
    2δθ of the observed separations at the triad's focal length."""
    a, b, c = tri.obs
    others = np.asarray([o for o in others if o not in (a, b, c)], np.int64)
    if len(tri) == 0 or len(others) == 0:
        return np.zeros(len(tri), bool)
    t_idx = np.repeat(np.arange(len(tri)), len(others))
    o_idx = np.tile(others, len(tri))
    f = tri.focal_px[t_idx]
    tol = 2 * tolerance_rad
    t_ad = ray_angle(p[a], p[o_idx], f)
    t_bd = ray_angle(p[b], p[o_idx], f)
    t_cd = ray_angle(p[c], p[o_idx], f)
    first, stop = _band(db, tri.I[t_idx], t_ad, np.full(len(t_idx), tol))
    q, entry = _expand(first, stop - first)
    if len(q) == 0:
        return np.zeros(len(tri), bool)
    big_d = db.nbr_star[entry]
    ok = (
        (np.abs(_arc(db.vectors[tri.J[t_idx[q]]], db.vectors[big_d]) - t_bd[q]) < tol)
        & (np.abs(_arc(db.vectors[tri.K[t_idx[q]]], db.vectors[big_d]) - t_cd[q]) < tol)
        & (big_d != tri.J[t_idx[q]])
        & (big_d != tri.K[t_idx[q]])
    )
    out = np.zeros(len(tri), bool)
    out[t_idx[q[ok]]] = True
    return out


__all__ = ["Triangles", "confirm", "ray_angle", "triangle_candidates"]
