"""How close centroid estimates come to the bound F⁻¹ of the ideal tracker (§7.2.9, App. E).

Two numerical checks the thesis states without a table:

- §7.2.9: the photon count of a star is Poisson with mean ι. If the centroid error for exactly
  N photons is Gaussian with variance 1/(N F₁) (Eq. 7.14, F₁ the information per photon), the
  rms error over the Poisson counts (given N ≥ 1: a star with no photon is not detected) is
  √(E[1/N | N ≥ 1] / F₁), while Eq. (7.14) with ι in place of N gives √(1/(ι F₁)). Their ratio
  r(ι) = √(ι E[1/N | N ≥ 1]) is computed here by the exact sum over N, and its largest distance
  from 1 over ι ≥ 1, 10, 100 compared with the thesis' 23 %, 6.4 % and 0.51 %.
- App. E assumes the measurement variance σᵢ² equals the bound σ²_min,i, i.e. an estimator that
  reaches F⁻¹. For the ideal tracker (a circular aperture of diameter D, no blur), photons land
  with the Airy pattern's density; in the reduced coordinate v = πDθ/λ the density is
  p(v) = (2J₁(v)/v)² / 4π and its information per photon and axis is 4∫J₂(v)²/v dv = 1, i.e.
  F₁ = π²D²/λ² (Eq. 7.14). A maximum-likelihood fit of the Airy centre to N simulated photons
  is run here and its variance × N F₁ compared with 1 (its 1σ from the trials' own spread),
  beside a centre of mass within the first dark ring (the kind of estimator a star tracker
  runs). The zeros of the Airy density make the curvature of log L per photon heavy-tailed
  (infinite variance), so the fit nears the bound only slowly in N: the thesis' ideal tracker
  assumes an estimator at the bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from scipy import special, stats

from ..results import RunResult

#: First zero of J₁: the Airy pattern's first dark ring in v = πDθ/λ.
FIRST_DARK_RING = 3.8317059702075125
#: Where photon radii switch from the tabulated encircled energy to its tail 1 − 2/(πv).
_TABLED_RADIUS = 200.0


def poisson_rms_ratio(expected: np.ndarray) -> np.ndarray:
    """r(ι) = √(ι E[1/N | N ≥ 1]) for N ~ Poisson(ι), shape of ``expected`` (ι ≥ 0.1): the
    rms centroid error over Poisson photon counts divided by Eq. (7.14)'s with N = ι (§7.2.9).
    The sum over N runs over ι ± 40√ι + 60, where the Poisson tails are < 1e-300."""
    iota = np.asarray(expected, dtype=float)
    ratio = np.empty(iota.shape)
    for index, mean in np.ndenumerate(iota):
        spread = 40.0 * np.sqrt(mean) + 60.0
        n = np.arange(max(1, int(mean - spread)), int(mean + spread) + 1)
        weights = stats.poisson.pmf(n, mean)
        ratio[index] = np.sqrt(mean * np.sum(weights / n) / stats.poisson.sf(0, mean))
    return ratio


def airy_photons(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Photon positions ``shape + (2,)`` drawn from the Airy pattern centred on 0, in
    v = πDθ/λ: radii by inverting the encircled energy 1 − J₀(v)² − J₁(v)² (tabulated to
    v = 200, beyond which 1 − 2/(πv) holds to O(v⁻²)), angles uniform."""
    grid = np.linspace(0.0, _TABLED_RADIUS, 400_001)
    energy = 1.0 - special.j0(grid) ** 2 - special.j1(grid) ** 2
    u = rng.random(shape)
    tail = u > energy[-1]
    radius = np.where(tail, 2.0 / (np.pi * (1.0 - np.where(tail, u, 0.0))), 0.0)
    radius[~tail] = np.interp(u[~tail], energy, grid)
    angle = rng.uniform(0.0, 2.0 * np.pi, shape)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)


def _airy_terms(photons: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, ...]:
    """Offsets x − c, radii r, log-likelihoods Σ log (2J₁(r)/r)² ``(trials,)`` and
    J₂(r)/(J₁(r) r) (J₂ = 2J₁/r − J₀) of ``photons`` ``(trials, N, 2)`` about ``centre``."""
    offset = photons - centre[:, None, :]
    r = np.linalg.norm(offset, axis=-1)
    small = r < 1e-6  # series: 2J₁/r = 1 − r²/8, J₂/(J₁ r) = 1/4 + O(r²)
    safe = np.where(small, 1.0, r)
    j0, j1 = special.j0(safe), special.j1(safe)
    amplitude = np.where(small, 1.0 - r**2 / 8, 2.0 * j1 / safe)
    ratio = np.where(small, 0.25, (2.0 * j1 / safe - j0) / (j1 * safe))
    return offset, np.sum(np.log(amplitude**2), axis=-1), ratio


def _airy_loglike(photons: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Σ log (2J₁(r)/r)² ``(trials,)``: ``_airy_terms``' log-likelihood alone."""
    r = np.maximum(np.linalg.norm(photons - centre[:, None, :], axis=-1), 1e-6)
    return np.sum(np.log((2.0 * special.j1(r) / r) ** 2), axis=-1)


def airy_centre_fit(
    photons: np.ndarray, iterations: int = 30, grid: int = 21
) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-likelihood Airy centres of ``photons`` ``(trials, N, 2)`` [v].

    The likelihood is multimodal on the scale of its own σ = 1/√N (a photon on a dark ring has
    density 0, and the rings of the far photons cut the surface into cells), so an ascent from
    one start finds a local maximum: the start is the best of a ``grid`` × ``grid`` lattice over
    ±4σ about the windowed centre of mass, and from there Fisher scoring climbs: the step
    ∇ log L / (N F₁), F₁ = 1 per photon in v and ∇ log L = Σ 2 J₂(r)/J₁(r) (x − c)/r, halved
    until log L does not decrease (a step halved 50 times is dropped). Returns the centres
    ``(trials, 2)`` and the last accepted step's length ``(trials,)``."""
    n = photons.shape[1]
    centre = _best_on_lattice(photons, windowed_centre_of_mass(photons), 4.0 / np.sqrt(n), grid)
    offset, loglike, ratio = _airy_terms(photons, centre)
    length = np.full(len(photons), np.inf)
    for _ in range(iterations):
        step = 2.0 * np.sum(ratio[..., None] * offset, axis=1) / n
        scale = np.ones(len(photons))
        todo = np.arange(len(photons))  # trials whose step is not yet accepted
        for _ in range(50):
            moved = centre[todo] + scale[todo, None] * step[todo]
            t_offset, t_loglike, t_ratio = _airy_terms(photons[todo], moved)
            # accept a step that does not lower log L beyond its rounding
            ok = t_loglike >= loglike[todo] - 1e-12 * np.abs(loglike[todo])
            done = todo[ok]
            centre[done], offset[done] = moved[ok], t_offset[ok]
            loglike[done], ratio[done] = t_loglike[ok], t_ratio[ok]
            length[done] = scale[done] * np.linalg.norm(step[done], axis=-1)
            todo = todo[~ok]
            if not len(todo):
                break
            scale[todo] /= 2
        length[todo] = 0.0
    return centre, length


def _best_on_lattice(
    photons: np.ndarray, middle: np.ndarray, half_width: float, points: int
) -> np.ndarray:
    """The point of highest likelihood, per trial, of a square lattice of ``points`` ×
    ``points`` over ``middle`` ± ``half_width`` ``(trials, 2)``."""
    best, where = np.full(len(photons), -np.inf), middle.copy()
    ticks = np.linspace(-half_width, half_width, points)
    for dx in ticks:
        for dy in ticks:
            candidate = middle + np.array([dx, dy])
            loglike = _airy_loglike(photons, candidate)
            higher = loglike > best
            best[higher], where[higher] = loglike[higher], candidate[higher]
    return where


def windowed_centre_of_mass(photons: np.ndarray, radius: float = FIRST_DARK_RING) -> np.ndarray:
    """Mean of the photons within ``radius`` [v] of their median, ``(trials, 2)``, recentred
    twice on its own result."""
    centre = np.median(photons, axis=1)
    for _ in range(3):
        inside = np.linalg.norm(photons - centre[:, None, :], axis=-1) <= radius
        centre = np.sum(photons * inside[..., None], axis=1) / np.sum(inside, axis=1)[:, None]
    return centre


@dataclass(frozen=True)
class CentroidEstimation:
    """§7.2.9's Poisson-versus-Gaussian figures and App. E's efficient estimator.

    Attributes:
        limits: the smallest ι of each of the thesis' statements (ι ≥ 1, 10, 100).
        largest_expected: ι up to which r(ι) is scanned (r → 1 + 1/(2ι) beyond the peak).
        n_grid: ι values, geometric from ``limits[0]`` to ``largest_expected``.
        photons: photon counts N of the estimator trials.
        n_trials: estimator trials per N (each gives an x and a y error).
    """

    limits: tuple[float, ...] = (1.0, 10.0, 100.0)
    largest_expected: float = 1e4
    n_grid: int = 20000
    photons: tuple[int, ...] = (10, 100, 1000)
    n_trials: int = 20000


def run_centroid_estimation(p: CentroidEstimation, seed: int) -> RunResult:
    iota = np.geomspace(p.limits[0], p.largest_expected, p.n_grid)
    error = poisson_rms_ratio(iota) - 1.0
    q: dict[str, float] = {}
    for limit in p.limits:
        q[f"§7.2.9 largest rms error of Eq. 7.14 with N = iota, iota >= {limit:g} [%]"] = float(
            100 * np.abs(error[iota >= limit]).max()
        )
    rng = np.random.default_rng(seed)
    efficiency = {"maximum likelihood": [], "centre of mass in the first dark ring": []}
    for n in p.photons:
        photons = airy_photons(rng, (p.n_trials, n))
        fit, last_step = airy_centre_fit(photons)
        for name, centre in (
            ("maximum likelihood", fit),
            ("centre of mass in the first dark ring", windowed_centre_of_mass(photons)),
        ):
            # variance per axis × N F₁ (F₁ = 1 in v): half the mean squared radial error, its
            # 1σ from the trials' own spread (no Gaussian assumption)
            squared = np.sum(centre**2, axis=-1) * n / 2
            label = f"App. E {name}: variance x N F1, N = {n}"
            q[label] = float(np.mean(squared))
            q[f"{label}, 1-sigma"] = float(np.std(squared, ddof=1) / np.sqrt(p.n_trials))
            efficiency[name].append((q[label], q[f"{label}, 1-sigma"]))
        q[f"App. E maximum likelihood: fits not converged, N = {n}"] = float(
            np.sum(last_step > 1e-9)
        )
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    ax0.semilogx(iota, 100 * error, label="ours: exact sum over N (Poisson, N ≥ 1)")
    for limit, thesis in zip(p.limits, (23.0, 6.4, 0.51), strict=False):
        ax0.hlines([thesis, -thesis], limit, p.largest_expected, colors="C3", linestyles=":")
    ax0.plot([], [], "C3:", label="thesis: |error| bounds for ι ≥ 1, 10, 100")
    ax0.set(xlabel="expected photons ι", ylabel="rms error of Eq. 7.14 with N = ι [%]")
    ax0.set_title("§7.2.9")
    ax0.legend(fontsize=8)
    for name, points in efficiency.items():
        ratio, sigma = np.array(points).T
        ax1.errorbar(p.photons, ratio, sigma, fmt="o", capsize=3, label=f"ours: {name} (±1σ)")
    ax1.set_xscale("log")
    ax1.axhline(1.0, color="C3", ls=":", label="thesis: the bound F⁻¹ (App. E, Eq. 7.14)")
    ax1.set(xlabel="photons N", ylabel="variance × N F₁", title="App. E")
    ax1.legend(fontsize=8)
    return RunResult(q, {}, {"centroid_estimation": fig})
