"""The identifier's switches and outcomes, shared by the reference Pyramid (``reference.py``,
whose module docstring states the rules) and the batched one (``pyramid.py``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from jaxtyping import ArrayLike, Float

from .pairs import CLOSE_RADIUS_DEG

ARCSEC = math.pi / (180 * 3600)
# |triple product| below which a triad counts as collinear (no handedness). A real triad at
# ≥ 1° separations with 1″ of centroid noise has |b_i·(b_j × b_k)| ≳ 1e-9; rounding gives 1e-16.
COLLINEAR = 1e-12
# δθ = K_PAIR · σ_pair, σ_pair = √2 σ (two independent centroids of per-axis noise σ): the
# §5.4.2 sweep on our observation model (experiments/sec_5_4_2_tolerance_sweep.toml, 2e5 scenes
# per value, v01) has its best success rate at δθ = 190″ for σ ≈ 70″ (k = 1.92), and the
# thesis' 170″ (k = 1.72) within 3σ of it; 1.9 rounds the best.
K_PAIR = 1.9
# position check (``PyramidConfig.position_check``): a candidate must lie within this many δθ of
# the direction the identified triad predicts for it. δθ = K σ_pair bounds a difference of two
# centroid errors; a correct candidate's offset from its prediction is one too (its own error
# and the triad's predicted position, whose error is at most σ_pair inside the triad's span),
# so a correct one falls outside 2δθ with probability ≤ exp(−2K²): 3e-3 at the thesis' 170″
# (K ≈ 1.72), 7e-4 at K_PAIR. A candidate on the *other* crossing of the separation bands
# (the triad's reflection of the observed position) lies degrees away.
POSITION_FACTOR = 2.0


def confusion_radius(delta: ArrayLike) -> ArrayLike:
    """The Pyramid's confusion radius (``POSITION_FACTOR`` + 1) δθ, in δθ's unit
    (``acceptance``'s confusable stars): the acceptance region reaches ``POSITION_FACTOR`` δθ
    from an observed direction that may itself be δθ from the star it images."""
    return (POSITION_FACTOR + 1) * delta


class Status(IntEnum):
    """Outcome of identifying one scene (module docstring for the precise rules)."""

    IDENTIFIED = 0
    NO_MATCH = 1
    AMBIGUOUS = 2
    TOO_FEW_STARS = 3
    GAVE_UP = 4
    OVERFLOW = 5  # batched identifier only: a fixed capacity was exceeded
    REJECTED = 6  # a pyramid was confirmed, but no false-match probability below the threshold
    MIRROR_IMAGE = 7  # not identified, but its mirror image is (flipped readout, a mirror)


@dataclass(frozen=True)
class PyramidConfig:
    """Every switch of the identifier (thesis §5.3–5.4; defaults: mfPyramid v03 core).

    Attributes:
        tolerance_arcsec: δθ, the pair-length tolerance [″] (§5.4.2: 170).
        kernel_kind: "PS" (original) or "EPS" (§5.3.2; mfPyramid v01+).
        max_kernels: kernels tried before giving up (§5.3.5; v02+: 15); None: unlimited.
        mirror_check_all_triads: mirror test for every candidate triangle (v03, §5.3.4);
            False: the v01/original behaviour (step 4 of the module docstring).
        magnitude_tolerance: open-interval magnitude filter [mag] (§5.3.6; thesis 0.9); None: off.
        colour_tolerances: one tolerance [mag] or None per colour column (§5.3.7; thesis 0.9,
            0.9 for B−V, V−I); None: no colour filter.
        min_sep_deg: smallest usable separation [deg] of an observed pair; None: the
            database's (0.03 × FOV diagonal by default).
        max_false_match: accept a confirmed kernel only if its false-match probability is
            below this (``acceptance``; not in the thesis); None: off.
        mirror_test: refuse a match whose stars fit the sky only reflected, and report a
            scene identified only mirrored as ``MIRROR_IMAGE`` (not in the thesis).
        position_check: a candidate of the confirmation and the remaining stars (steps 6–7)
            must also lie within ``POSITION_FACTOR`` δθ of the direction the identified triad
            predicts for it (not in the thesis: separations to three stars are met at two
            crossings, the second a reflection of the first).
        withhold_confusable: never give a catalogue star that another star of the sky may be
            mistaken for (a close neighbour in the database's neighbour catalogue:
            ``acceptance.confusable_stars``) as an identity (not in the thesis); for δθ up to
            ``pairs.CLOSE_RADIUS_DEG`` / (``POSITION_FACTOR`` + 1) (600″).
    """

    tolerance_arcsec: float = 170.0
    kernel_kind: str = "EPS"
    max_kernels: int | None = 15
    mirror_check_all_triads: bool = True
    magnitude_tolerance: float | None = None
    colour_tolerances: tuple[float | None, ...] | None = None
    min_sep_deg: float | None = None
    max_false_match: float | None = None
    mirror_test: bool = False
    position_check: bool = False
    withhold_confusable: bool = False

    def __post_init__(self) -> None:
        if not self.tolerance_arcsec > 0:
            raise ValueError("tolerance_arcsec must be positive")
        if self.kernel_kind not in ("PS", "EPS"):
            raise ValueError(f"kernel_kind must be 'PS' or 'EPS', not {self.kernel_kind!r}")
        if self.max_kernels is not None and self.max_kernels < 1:
            raise ValueError("max_kernels must be None or >= 1")
        if self.magnitude_tolerance is not None and not self.magnitude_tolerance > 0:
            raise ValueError("magnitude_tolerance must be None or positive")
        if self.max_false_match is not None and not 0 < self.max_false_match <= 1:
            raise ValueError(
                f"max_false_match must be None or in (0, 1], got {self.max_false_match!r}"
            )
        if self.withhold_confusable and (
            confusion_radius(self.tolerance_arcsec) > CLOSE_RADIUS_DEG * 3600
        ):
            raise ValueError(
                f"withhold_confusable reads neighbours within {CLOSE_RADIUS_DEG}°, so it "
                f"serves δθ ≤ {CLOSE_RADIUS_DEG * 3600 / (POSITION_FACTOR + 1):g}″, not "
                f"{self.tolerance_arcsec}″"
            )
        if self.colour_tolerances is not None:
            object.__setattr__(self, "colour_tolerances", tuple(self.colour_tolerances))
            if any(t is not None and not t > 0 for t in self.colour_tolerances):
                raise ValueError("colour tolerances must be None or positive")

    @classmethod
    def v01(cls) -> PyramidConfig:
        """mfPyramid v01 (§5.4.4): EPS, no kernel limit, mirror test skipped for a unique
        triangle when n ≥ 4, no filters."""
        return cls(max_kernels=None, mirror_check_all_triads=False)

    @classmethod
    def v03(cls) -> PyramidConfig:
        """mfPyramid v03 with every feature on (Table 5.9): 15 kernels, mirror test for all
        triads, magnitude and B−V, V−I filters at ±0.9."""
        return cls(
            max_kernels=15,
            mirror_check_all_triads=True,
            magnitude_tolerance=0.9,
            colour_tolerances=(0.9, 0.9),
        )

    def switches(self) -> PyramidConfig:
        """The discrete part, what the batched identifier compiles for: every continuous value
        replaced by 1.0 (None stays None, the number of colour tolerances stays), so that
        configs differing only in their tolerances share one compiled program; the values
        themselves travel as ``Tolerances`` (traced)."""
        colours = self.colour_tolerances
        return dataclasses.replace(
            self,
            tolerance_arcsec=1.0,
            magnitude_tolerance=None if self.magnitude_tolerance is None else 1.0,
            colour_tolerances=None
            if colours is None
            else tuple(None if t is None else 1.0 for t in colours),
            max_false_match=None if self.max_false_match is None else 1.0,
            min_sep_deg=None if self.min_sep_deg is None else 1.0,
        )

    def tolerances(self, chance_probability: float) -> Tolerances:
        """The continuous part as arrays (``switches`` the rest); ``chance_probability`` is
        ``acceptance.chance_identification_probability`` of the catalogue at this δθ."""
        colours = [math.nan if t is None else t for t in self.colour_tolerances or ()]
        optional = (
            self.magnitude_tolerance,
            self.max_false_match,
            None if self.min_sep_deg is None else math.radians(self.min_sep_deg),
        )
        magnitude, max_false_match, min_sep = (math.nan if x is None else x for x in optional)
        # numpy, not jnp: no device transfer per call (the jitted call moves them with its
        # other arguments; a one-scene identify is latency-bound)
        values = (self.tolerance_arcsec * ARCSEC, magnitude, colours, max_false_match)
        return Tolerances(
            *(np.asarray(x, np.float64) for x in values + (chance_probability, min_sep))
        )

    def for_noise(self, sigma_arcsec: float, k: float = K_PAIR) -> PyramidConfig:
        """This config with δθ = k √2 σ [″] for scenes whose per-axis centroid noise σ [″] is
        known (``K_PAIR``); the thesis' configs keep their 170″."""
        if not (sigma_arcsec > 0 and k > 0):
            raise ValueError(f"sigma_arcsec and k must be positive, got {sigma_arcsec}, {k}")
        return dataclasses.replace(self, tolerance_arcsec=k * math.sqrt(2) * sigma_arcsec)


class Tolerances(NamedTuple):
    """A ``PyramidConfig``'s continuous values as traced scalars (``PyramidConfig.tolerances``):
    a sweep over any of them compiles the batched identifier once. A value whose switch is off
    (None in the config) is NaN here and never read. A NamedTuple (a pytree, as a Module
    would be), built per ``identify`` call in 0.2 µs where an ``eqx.Module`` took 9 µs.

    Attributes:
        pair: δθ [rad].
        magnitude: magnitude-filter tolerance [mag].
        colours: colour-filter tolerances [mag], ``(len(colour_tolerances),)``.
        max_false_match: acceptance threshold on the false-match probability.
        chance_probability: p of one chance match (``acceptance`` module docstring).
        min_sep: smallest usable separation [rad] (``min_sep_deg``; NaN: the database's).
    """

    pair: Float[ArrayLike, ""]
    magnitude: Float[ArrayLike, ""]
    colours: Float[ArrayLike, " k"]
    max_false_match: Float[ArrayLike, ""]
    chance_probability: Float[ArrayLike, ""]
    min_sep: Float[ArrayLike, ""]


__all__ = [
    "ARCSEC",
    "COLLINEAR",
    "K_PAIR",
    "POSITION_FACTOR",
    "confusion_radius",
    "PyramidConfig",
    "Status",
    "Tolerances",
]
