"""Catalogue → lower bound: per-star (T, C), and Fisher accumulation by magnitude (§7.2.5–7.3.3).

Every star with a finite magnitude and colour becomes a black body: T from its colour index
(clamped, §7.2.5), C from its magnitude (Eq. 7.9). Its information C T⁵ (I − r rᵀ) (Eq. 7.21,
7.24 without the constant) is added to the bin of its magnitude. Sums over bins are exact, so
``FisherAccumulator`` gives the curve 1/tr P versus the number of brightest stars (Fig. 7.7) at
the bin edges in bounded memory, whatever the catalogue's size; accumulators add, so chunks of a
stream, or partitions on a cluster (``bound.distributed``), combine exactly.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np

import photometry as ph
from photometry.bands import registry_generation
from photometry.precision import require_x64
from photometry.synthetic import as_system
from photometry.units import value_in
from startrack_jax.catalog import StarTable
from startrack_jax.errors import UsageError

from .attitude import trace_of_covariance
from .checks import count_or_none, positive_finite
from .fisher import FISHER_CONSTANT, expected_photons


@dataclass(frozen=True)
class StarModel:
    """How catalogue photometry becomes black bodies.

    Attributes:
        magnitude: band of the magnitude giving C (e.g. "V", "J", "G").
        colour: band pair of the colour index giving T (e.g. ("B", "V")); None: every star gets
            ``fixed_temperature`` (for single-band catalogues such as the Gaia bundle).
        t_min, t_max: temperature clamps [K] (§7.2.5, §7.3.2.1).
        fixed_temperature: T [K] when ``colour`` is None.
    """

    magnitude: str = "V"
    colour: tuple[str, str] | None = ("B", "V")
    t_min: float = 2000.0
    t_max: float = 30000.0
    fixed_temperature: float = 5772.0


@jax.jit
def _dilution(system: ph.PhotometricSystem, magnitude, temperature):
    m_bb = ph.system_magnitudes(system, temperature)[..., 0]
    return 10.0 ** (0.4 * (m_bb - magnitude))  # Eq. 7.9


def star_parameters(
    table: StarTable, model: StarModel = StarModel()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Black-body (T [K], C, usable) for every star of ``table``.

    Stars without a finite magnitude or colour are not usable (T, C NaN); the caller decides
    (the bound ignores them and reports how many).
    """
    mag = np.asarray(table.magnitude(model.magnitude), dtype=float)
    system = as_system((model.magnitude,))
    if model.colour is None:  # one temperature: one black-body magnitude for all stars
        usable = np.isfinite(mag)
        t = np.where(usable, model.fixed_temperature, np.nan)
        m_bb = float(ph.system_magnitudes(system, model.fixed_temperature)[0])
        return t, np.where(usable, 10.0 ** (0.4 * (m_bb - mag)), np.nan), usable  # Eq. 7.9
    ci = np.asarray(table.colour(*model.colour), dtype=float)
    usable = np.isfinite(mag) & np.isfinite(ci)
    t = _temperatures(_relation(model), np.where(usable, ci, np.nan))
    safe_t = np.where(usable, t, model.t_max)
    c = np.asarray(_dilution(system, jnp.asarray(np.where(usable, mag, 0.0)), safe_t))
    return np.where(usable, t, np.nan), np.where(usable, c, np.nan), usable


def _temperatures(rel: ph.ColourTemperatureRelation, ci: np.ndarray) -> np.ndarray:
    """T(CI) solved once per distinct colour value (catalogues quote colours to 1 mmag, so a
    chunk of 10⁶ stars has a few thousand), padded to a multiple of 1024 to bound recompiles."""
    values, inverse = np.unique(ci, return_inverse=True)
    size = -(-len(values) // 1024) * 1024
    padded = np.concatenate([values, np.full(size - len(values), np.nan)])
    return np.asarray(rel.temperature(jnp.asarray(padded)))[: len(values)][inverse]


def _relation(model: StarModel) -> ph.ColourTemperatureRelation:
    return _cached_relation(model.colour, model.t_min, model.t_max, registry_generation())


@cache
def _cached_relation(
    colour: tuple[str, str], t_min: float, t_max: float, generation: int
) -> ph.ColourTemperatureRelation:
    """``generation`` (``photometry.bands.registry_generation``): a re-registered band rebuilds."""
    return ph.colour_temperature_relation(*colour, t_min, t_max)


#: Stars per slice of ``FisherAccumulator.add_stars`` (its temporaries: a few MB).
SLICE = 1 << 17
_expected_photons = jax.jit(expected_photons)


def _photon_counts(t: np.ndarray, c: np.ndarray, d: float, e: float) -> np.ndarray:
    """ι of ≤ ``SLICE`` stars by one compiled program of ``SLICE`` stars (padded with T = C =
    1): one compile whatever the number of stars."""
    n = len(t)
    pad = SLICE - n
    iota = _expected_photons(
        np.pad(t, (0, pad), constant_values=1.0), np.pad(c, (0, pad), constant_values=1.0), d, e
    )
    return np.asarray(iota)[:n]


def _binned_blocks(keys: np.ndarray, w: np.ndarray, r: np.ndarray, n: int) -> np.ndarray:
    """Σ_{i: key_i = k} w_i (I₃ − r_i r_iᵀ) for every key k < n, shape ``(n, 3, 3)`` (Eq. 7.21).

    Six weighted ``bincount`` passes (the symmetric entries) and one for the trace term, on
    contiguous columns (the components of ``r`` ``(m, 3)`` copied once, w·r formed once)."""
    out = np.empty((n, 3, 3))
    total = np.bincount(keys, weights=w, minlength=n)
    columns = np.ascontiguousarray(r.T)
    weighted = w * columns
    for i in range(3):
        for j in range(i, 3):
            s = np.bincount(keys, weights=weighted[i] * columns[j], minlength=n)
            out[:, i, j] = out[:, j, i] = (total if i == j else 0.0) - s
    return out


@dataclass
class FisherAccumulator:
    """Σ C T⁵ (I − r rᵀ) and star counts per magnitude bin, for all stars and for the stars
    expected to give at least one photon with the ``photon_cut`` tracker (§7.3.3).

    Attributes:
        edges: magnitude bin edges [mag], shape ``(n_bins + 1,)``; stars outside are counted in
            ``outside`` and ignored.
        photon_cut: (D [m], t [s]) of the tracker that defines ι ≥ 1 (thesis: 0.1 m, 0.01 s).
    """

    edges: np.ndarray = field(default_factory=lambda: np.arange(-2.0, 25.0001, 0.01))
    photon_cut: tuple[float, float] = (0.1, 0.01)
    counts: np.ndarray = field(init=False)
    matrices: np.ndarray = field(init=False)
    counts_cut: np.ndarray = field(init=False)
    matrices_cut: np.ndarray = field(init=False)
    unusable: int = 0
    outside: int = 0
    log_iota_offset: float = 0.0  # Σ (log10 ι + 0.4 m) over binned stars, for iota_magnitude()

    def __post_init__(self) -> None:
        n = len(self.edges) - 1
        self.counts = np.zeros(n, dtype=np.int64)
        self.counts_cut = np.zeros(n, dtype=np.int64)
        self.matrices = np.zeros((n, 3, 3))
        self.matrices_cut = np.zeros((n, 3, 3))

    def add_stars(
        self,
        unit_vectors: np.ndarray,
        magnitude: np.ndarray,
        temperature: np.ndarray,
        dilution: np.ndarray,
    ) -> FisherAccumulator:
        """Add stars (rows with NaN T or C are counted as unusable). Returns self.

        Runs over slices of ``SLICE`` stars, so that the temporaries stay small: whole chunks
        of 1e6 stars ran at 0.7× the speed (benchmarks/bench_bound.py: 8.9e6 against 1.27e7
        stars/s), their ~20 temporaries of 8 MB faulted in afresh on every call."""
        arrays = [np.asarray(a) for a in (unit_vectors, magnitude, temperature, dilution)]
        for start in range(0, len(arrays[2]), SLICE):
            self._add_slice(*(a[start : start + SLICE] for a in arrays))
        return self

    def _add_slice(
        self,
        unit_vectors: np.ndarray,
        magnitude: np.ndarray,
        temperature: np.ndarray,
        dilution: np.ndarray,
    ) -> None:
        """``add_stars`` of at most ``SLICE`` stars."""
        ok = np.isfinite(temperature) & np.isfinite(dilution) & np.isfinite(magnitude)
        n_ok = int(np.count_nonzero(ok))
        self.unusable += len(ok) - n_ok
        step = self.edges[1] - self.edges[0]
        if np.allclose(np.diff(self.edges), step):  # uniform bins: O(1) per star
            b = np.floor((np.where(ok, magnitude, self.edges[0]) - self.edges[0]) / step)
            b = b.astype(np.int64)
        else:
            b = np.searchsorted(self.edges, magnitude, side="right") - 1
        inside = ok & (b >= 0) & (b < len(self.counts))
        n_inside = int(np.count_nonzero(inside))
        self.outside += n_ok - n_inside
        t, c, r, m = temperature, dilution, unit_vectors, magnitude
        if n_inside < len(inside):  # copies only when some star is dropped
            b, t, c, r, m = b[inside], t[inside], c[inside], r[inside], m[inside]
        t2 = t * t
        w = c * (t2 * t2 * t)  # C T⁵ (Eq. 7.24)
        d, e = self.photon_cut
        iota = _photon_counts(t, c, d, e)
        self.log_iota_offset += float(np.sum(np.log10(iota)) + 0.4 * np.sum(m))
        # one pass for both sums: key 2·bin + (ι ≥ 1); all stars = both keys of a bin, the
        # photon-cut sums = the odd keys
        n = len(self.counts)
        keys = 2 * b + (iota >= 1.0)
        counts = np.bincount(keys, minlength=2 * n).reshape(n, 2)
        mats = _binned_blocks(keys, w, r, 2 * n).reshape(n, 2, 3, 3)
        self.counts += counts.sum(axis=1)
        self.counts_cut += counts[:, 1]
        self.matrices += mats[:, 0] + mats[:, 1]
        self.matrices_cut += mats[:, 1]

    def add_table(self, table: StarTable, model: StarModel = StarModel()) -> FisherAccumulator:
        """Add every star of a catalogue (chunk) under ``model``. Returns self."""
        t, c, _ = star_parameters(table, model)
        return self.add_stars(
            table.unit_vectors(), np.asarray(table.magnitude(model.magnitude)), t, c
        )

    def merge(self, other: FisherAccumulator) -> FisherAccumulator:
        """Sum of two accumulators with the same bins and cut (associative, commutative)."""
        if not (np.array_equal(self.edges, other.edges) and self.photon_cut == other.photon_cut):
            raise ValueError("accumulators differ in bins or photon cut")
        out = FisherAccumulator(self.edges, self.photon_cut)
        for name in ("counts", "matrices", "counts_cut", "matrices_cut"):
            setattr(out, name, getattr(self, name) + getattr(other, name))
        out.unusable = self.unusable + other.unusable
        out.outside = self.outside + other.outside
        out.log_iota_offset = self.log_iota_offset + other.log_iota_offset
        return out

    def iota_magnitude(self) -> float:
        """Magnitude at which a typical accumulated star gives ι = 1 photon with the
        ``photon_cut`` tracker: ι ∝ 10^(−0.4 m) at fixed T, so m₁ = mean(log10 ι + 0.4 m)/0.4."""
        return self.log_iota_offset / max(int(self.counts.sum()), 1) / 0.4

    def curve(
        self,
        diameter: float | np.ndarray = 1.0,
        exposure: float | np.ndarray = 1.0,
        photon_cut: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(limiting magnitude, N brightest stars, 1/tr P [rad⁻²]) at every non-empty bin edge,
        for a tracker of diameter D [m] and exposure t [s] (or length/time Quantities).

        ``photon_cut``: keep only stars with ι ≥ 1 (the thesis' lower curve, §7.3.3).
        """
        diameter, exposure = _tracker(diameter, exposure)
        counts = self.counts_cut if photon_cut else self.counts
        mats = self.matrices_cut if photon_cut else self.matrices
        n = np.cumsum(counts)
        cum = np.cumsum(mats, axis=0) * FISHER_CONSTANT * diameter**4 * exposure  # Eq. 7.19
        keep = (counts > 0) & (n >= 3)
        info = 1.0 / np.asarray(trace_of_covariance(jnp.asarray(cum[keep])))
        return self.edges[1:][keep], n[keep], info

    def theta_rms(
        self,
        diameter: float | np.ndarray = 1.0,
        exposure: float | np.ndarray = 1.0,
        photon_cut: bool = False,
    ) -> float:
        """θ_rms,min [rad] of all accumulated stars (Eq. 7.22–7.23); D [m], t [s] (or length
        and time Quantities)."""
        diameter, exposure = _tracker(diameter, exposure)
        mats = (self.matrices_cut if photon_cut else self.matrices).sum(axis=0)
        f = mats * FISHER_CONSTANT * diameter**4 * exposure
        return float(np.sqrt(trace_of_covariance(jnp.asarray(f))))


def _tracker(diameter: object, exposure: object) -> tuple:
    """(D [m], t [s]) with length and time Quantities converted."""
    return value_in(diameter, "m", "diameter"), value_in(exposure, "s", "exposure")


def accumulate(
    chunks: Iterable[StarTable],
    model: StarModel = StarModel(),
    accumulator: FisherAccumulator | None = None,
) -> FisherAccumulator:
    """Stream catalogue chunks (e.g. ``iter_2mass``) into one accumulator, one chunk in memory."""
    acc = FisherAccumulator() if accumulator is None else accumulator
    for chunk in chunks:
        acc.add_table(chunk, model)
    return acc


def catalog_bound(
    table: StarTable,
    magnitude: str = "V",
    colour: tuple[str, str] | None = ("B", "V"),
    diameter: float | np.ndarray = 1.0,
    exposure: float | np.ndarray = 1.0,
    n_brightest: int | np.integer | None = None,
    t_min: float | np.ndarray = 2000.0,
    t_max: float | np.ndarray = 30000.0,
) -> float:
    """θ_rms,min [rad] of the ideal spherical tracker over a star table (Eq. 7.19–7.22).

    Args:
        table: stars (``startrack_jax.catalog``).
        magnitude, colour: photometry giving C and T (``colour=None``: T = 5772 K for all).
        diameter, exposure: D [m], t [s] (or length and time Quantities).
        n_brightest: use only the N brightest usable stars in ``magnitude`` (an integer ≥ 1, or
            None for all).
        t_min, t_max: colour-temperature clamps [K] (or temperature Quantities),
            0 < t_min < t_max.

    Raises:
        UsageError (a ``ValueError``): a non-positive or non-finite D, t or clamp, an
            ``n_brightest`` that is not a positive integer, an empty table, or fewer than two
            usable stars (one star leaves the roll about it undetermined: θ would be infinite).
        KeyError: the table lacks the band or colour.
    """
    require_x64("catalog_bound")
    diameter, exposure = _tracker(diameter, exposure)
    diameter, exposure = (
        positive_finite(diameter, "diameter"),
        positive_finite(exposure, "exposure"),
    )
    t_min, t_max = value_in(t_min, "K", "t_min"), value_in(t_max, "K", "t_max")
    t_min, t_max = positive_finite(t_min, "t_min"), positive_finite(t_max, "t_max")
    if t_min >= t_max:
        raise UsageError(f"t_min ({t_min:g} K) must be below t_max ({t_max:g} K)")
    n_brightest = count_or_none(n_brightest, "n_brightest")
    if len(table) == 0:
        raise UsageError(f"{table.catalog}: the star table is empty")
    model = StarModel(magnitude, colour, t_min, t_max)
    t, c, usable = star_parameters(table, model)
    usable &= np.isfinite(table.ra) & np.isfinite(table.dec)
    n_usable = int(usable.sum())
    if n_usable < 2:
        raise UsageError(
            f"{table.catalog}: {n_usable} of {len(table)} stars usable (finite "
            f"{magnitude} and {colour or 'fixed T'}); the bound needs at least 2"
        )
    mag = np.asarray(table.magnitude(magnitude))
    order = np.argsort(np.where(usable, mag, np.inf), kind="stable")[:n_usable]
    if n_brightest is not None:
        order = order[:n_brightest]
    r = table.unit_vectors()[order]
    w = c[order] * t[order] ** 5
    f = (w.sum() * np.eye(3) - np.einsum("n,ni,nj->ij", w, r, r)) * FISHER_CONSTANT
    return float(np.sqrt(trace_of_covariance(jnp.asarray(f * diameter**4 * exposure))))
