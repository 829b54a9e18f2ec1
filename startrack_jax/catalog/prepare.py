"""Catalogue preparation: PROC_CAT (thesis §4.2.2–4.3, app. B.1.4) and the READCAT + PROC_CAT
chain, as functions of ``StarTable`` (READCAT itself, §4.2.1: ``readcat.py``). PROC_CAT (§4.2.2,
``merge_close_stars``): replace stars closer than the merge radius (0.05° in the thesis) by
their photometric centre, Eq. (4.2)–(4.3) = Eq. (B.3)–(B.4), pass after pass until nothing
merges (Fig. 4.3), then sort by magnitude. ``prepare_catalog`` merges the whole catalogue before
the magnitude cut, as §4.2.1 recommends, so that faint companions still pull the photometric
centres of brighter stars.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from .readcat import INSTRUMENTAL_BAND, readcat_steps
from .table import StarTable
from .tangent import proper_motion_vectors, ra_dec, tangent_components

COLOUR_OPTIONS = ("a", "b")  # §4.3; option c) is b) with one band for all (``merge_close_stars``)


# ---------------------------------------------------------------------------------------------
# PROC_CAT (§4.2.2, §4.3, app. B.1.4)


@dataclass(frozen=True)
class MergeStatistics:
    """What PROC_CAT reports (§4.2.2).

    Attributes:
        input_stars: entries read.
        output_stars: entries written (single stars and photometric centres).
        stars_merged: input entries that ended up in a photometric centre.
        groups_merged: photometric centres (equivalent stars) created.
        iterations: passes that merged something (Fig. 4.3: a chain needs several); one more
            pass found nothing to merge.
        largest_group: input entries in the largest entry written (1 if nothing merged, 0 for
            an empty catalogue).
    """

    input_stars: int
    output_stars: int
    stars_merged: int
    groups_merged: int
    iterations: int
    largest_group: int


def _flux(magnitudes: np.ndarray) -> np.ndarray:
    """Brightness B = 10^(−0.4 m), Eq. (4.3); NaN magnitude gives NaN."""
    return 10.0 ** (-0.4 * np.asarray(magnitudes, dtype=np.float64))


def _band_magnitude(table: StarTable, band: str) -> np.ndarray:
    """Magnitudes in ``band``: catalogued, or a catalogued magnitude plus/minus a colour
    (e.g. I = V − (V − I), B = V + (B − V))."""
    if band in table.magnitudes:
        return table.magnitudes[band]
    for (b1, b2), colour in table.colours.items():
        if b1 == band and b2 in table.magnitudes:
            return table.magnitudes[b2] + colour
        if b2 == band and b1 in table.magnitudes:
            return table.magnitudes[b1] - colour
    raise KeyError(f"{table.catalog}: no {band!r} magnitudes and no colour giving them")


def _group_sum(label: np.ndarray, n_groups: int, values: np.ndarray) -> np.ndarray:
    """Sums of ``values`` (``(n,)`` or ``(n, k)``) over the rows of each group."""
    if values.ndim == 1:
        return np.bincount(label, weights=values, minlength=n_groups)
    return np.stack(
        [
            np.bincount(label, weights=values[:, j], minlength=n_groups)
            for j in range(values.shape[1])
        ],
        axis=1,
    )


def _effective_weights(weights: np.ndarray, label: np.ndarray, n_groups: int) -> np.ndarray:
    """Brightness weights, equal weights inside a group whose members all lack a magnitude."""
    total = _group_sum(label, n_groups, weights)
    return np.where(total[label] > 0.0, weights, 1.0)


def _centres(unit: np.ndarray, weights: np.ndarray, label: np.ndarray, n_groups: int) -> np.ndarray:
    """Photometric centres R_sum/‖R_sum‖, R_sum = Σ b_i R_i, Eq. (B.3)–(B.4), ``(g, 3)``."""
    w = _effective_weights(weights, label, n_groups)
    r_sum = _group_sum(label, n_groups, w[:, None] * unit)
    return r_sum / np.linalg.norm(r_sum, axis=1, keepdims=True)


def _merge_pass(pairs: np.ndarray, brightness: np.ndarray) -> np.ndarray:
    """One PROC_CAT pass: the entry each current entry merges into (itself if none).

    Pivots are taken brightest first (ties: lower index); a pivot absorbs every entry within
    the radius that no earlier pivot took (Fig. 4.3a), and those no longer act as pivots.
    Entries are only compared with the pivot, not with each other, so chains need more passes.
    """
    n = len(brightness)
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(src, kind="stable")
    src, dst = src[order], dst[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))])
    nodes = np.unique(src)
    parent = np.arange(n)
    taken = np.zeros(n, dtype=bool)
    for pivot in nodes[np.lexsort((nodes, -brightness[nodes]))]:
        if taken[pivot]:
            continue
        taken[pivot] = True
        near = dst[indptr[pivot] : indptr[pivot + 1]]
        near = near[~taken[near]]
        taken[near] = True
        parent[near] = pivot
    return parent


def _find_groups(
    unit: np.ndarray, weights: np.ndarray, radius_deg: float
) -> tuple[np.ndarray, int]:
    """Group label of every star after PROC_CAT passes until nothing merges, and the number of
    passes that merged. Distances are chords 2 sin(θ/2) between unit vectors (k-d tree)."""
    chord = 2.0 * np.sin(np.radians(radius_deg) / 2.0)
    label = np.arange(len(unit))
    centres, brightness = unit, weights
    iterations = 0
    while True:
        pairs = cKDTree(centres).query_pairs(chord, output_type="ndarray")
        if len(pairs) == 0:
            return label, iterations
        parent = _merge_pass(pairs, brightness)
        _, label = np.unique(parent[label], return_inverse=True)
        iterations += 1
        n_groups = int(label.max()) + 1
        centres = _centres(unit, weights, label, n_groups)
        brightness = _group_sum(label, n_groups, weights)


def _combined_magnitude(
    mags: np.ndarray, label: np.ndarray, n_groups: int, use: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(−2.5 log10 Σ 10^(−0.4 m), Σ flux) over each group's members with a finite magnitude
    (and ``use``); NaN where a group has none."""
    flux = _flux(mags)
    ok = np.isfinite(flux) if use is None else np.isfinite(flux) & use
    total = _group_sum(label, n_groups, np.where(ok, flux, 0.0))
    has = _group_sum(label, n_groups, ok.astype(np.float64)) > 0
    m = -2.5 * np.log10(np.where(has, total, 1.0))
    return np.where(has, m, np.nan), total


def _combined_error(
    errors: np.ndarray, flux: np.ndarray, total: np.ndarray, label: np.ndarray, n_groups: int
) -> np.ndarray:
    """Error of a combined magnitude or colour: √(Σ (b_i σ_i)²)/Σ b_i, first order."""
    term = flux * errors
    ok = np.isfinite(term)
    var = _group_sum(label, n_groups, np.where(ok, term * term, 0.0))
    has = _group_sum(label, n_groups, ok.astype(np.float64)) > 0
    return np.where(has & (total > 0), np.sqrt(var) / np.where(total > 0, total, 1.0), np.nan)


def _combine(table: StarTable, label: np.ndarray, weights: np.ndarray) -> StarTable:
    """One entry per group: the brightest member's row, replaced where the group has several
    members by its photometric centre and combined photometry (``merge_close_stars``)."""
    n_groups = int(label.max()) + 1
    idx = np.arange(len(table))
    order = np.lexsort((idx, -weights, label))
    first = order[np.unique(label[order], return_index=True)[1]]  # brightest member per group
    size = np.bincount(label, minlength=n_groups)
    multi = size > 1
    pick = lambda combined, own: np.where(multi, combined, own[first])  # noqa: E731

    unit = table.unit_vectors()
    w = _effective_weights(weights, label, n_groups)
    centre = _centres(unit, weights, label, n_groups)
    ra, dec = ra_dec(centre)

    mu = proper_motion_vectors(table)
    has_pm = np.all(np.isfinite(mu), axis=1)
    mu_sum = _group_sum(label, n_groups, np.where(has_pm[:, None], w[:, None] * mu, 0.0))
    r_sum = _group_sum(label, n_groups, np.where(has_pm[:, None], w[:, None] * unit, 0.0))
    r_norm = np.linalg.norm(r_sum, axis=1, keepdims=True)
    any_pm = r_norm[:, 0] > 0
    mu_c = np.where(any_pm[:, None], mu_sum / np.where(any_pm, r_norm[:, 0], 1.0)[:, None], np.nan)
    pm_ra, pm_dec = tangent_components(mu_c, centre, ra, dec)

    has_plx = np.isfinite(table.parallax)
    plx_w = _group_sum(label, n_groups, np.where(has_plx, w, 0.0))
    plx_sum = _group_sum(label, n_groups, np.where(has_plx, w * table.parallax, 0.0))
    plx = np.where(plx_w > 0, plx_sum / np.where(plx_w > 0, plx_w, 1.0), np.nan)

    magnitudes = {
        band: pick(_combined_magnitude(mags, label, n_groups)[0], mags)
        for band, mags in table.magnitudes.items()
    }
    magnitude_errors = {}
    for band, err in table.magnitude_errors.items():
        mags = _band_magnitude(table, band)
        _, total = _combined_magnitude(mags, label, n_groups)
        magnitude_errors[band] = pick(
            _combined_error(err, _flux(mags), total, label, n_groups), err
        )

    colours, colour_errors = {}, {}
    for (b1, b2), colour in table.colours.items():
        m1, m2 = _band_magnitude(table, b1), _band_magnitude(table, b2)
        both = np.isfinite(m1) & np.isfinite(m2)
        c1, t1 = _combined_magnitude(m1, label, n_groups, both)
        c2, t2 = _combined_magnitude(m2, label, n_groups, both)
        colours[(b1, b2)] = pick(c1 - c2, colour)
        if (b1, b2) in table.colour_errors:
            err = table.colour_errors[(b1, b2)]
            # the colour moves the band it is added to: b1 if b2 is the catalogued magnitude
            m_moved, t_moved = (m1, t1) if b2 in table.magnitudes else (m2, t2)
            flux = np.where(both, _flux(m_moved), np.nan)
            colour_errors[(b1, b2)] = pick(
                _combined_error(err, flux, t_moved, label, n_groups), err
            )

    flags = {
        name: pick(_group_sum(label, n_groups, f.astype(np.float64)) > 0, f)
        for name, f in table.flags.items()
    }
    flags["merged"] = multi | (flags["merged"] if "merged" in flags else False)

    out = table.select(first)
    return replace(
        out,
        ra=pick(ra, table.ra),
        dec=pick(dec, table.dec),
        pm_ra=pick(pm_ra, table.pm_ra),
        pm_dec=pick(pm_dec, table.pm_dec),
        parallax=pick(plx, table.parallax),
        magnitudes=magnitudes,
        magnitude_errors=magnitude_errors,
        colours=colours,
        colour_errors=colour_errors,
        flags=flags,
    )


def merge_close_stars(
    table: StarTable,
    radius_deg: float = 0.05,
    colour_option: str = "b",
    band: str = "V",
    bands: tuple[str, ...] = ("B", "V", "I"),
) -> tuple[StarTable, MergeStatistics]:
    """PROC_CAT (§4.2.2): merge stars closer than ``radius_deg`` into photometric centres.

    A pass takes pivots brightest first; each pivot and the not yet merged stars within the
    radius of it become one entry at their photometric centre R_eq = Σ B_i R_i / ‖Σ B_i R_i‖,
    B_i = 10^(−0.4 m_i) (Eq. 4.2–4.3, B.3–B.4), with brightness Σ B_i. Passes repeat on the
    result until one merges nothing (Fig. 4.3); centres are always computed from the original
    stars of a group. Neighbours come from a k-d tree on the unit vectors (chord 2 sin(θ/2)),
    so a pass costs O(N log N). The output is sorted by magnitude in ``band`` (brightest first,
    stable, NaN last); merging it again changes nothing.

    An entry for a group takes the identifier of its brightest member and the flag ``merged``;
    its other flags are OR-ed over the members. Every band's magnitude is the combined
    m = −2.5 log10 Σ 10^(−0.4 m_i), every colour the difference of the combined magnitudes of
    its two bands (a band missing from ``magnitudes`` comes from a colour, e.g. B = V + (B − V),
    I = V − (V − I)), i.e. the colour of the group's total light; errors propagate to first
    order. Proper motion is the motion of the photometric centre, Σ B_i μ_i / ‖Σ B_i R_i‖
    projected on the sky, and the parallax the B-weighted mean. Members lacking a value are left
    out of that value (NaN only if all lack it); a member without a magnitude in the weighting
    band has zero weight (equal weights if every member lacks one).

    Colour star trackers (§4.3): the photometric centre of a group depends on the band.
    ``colour_option`` picks the thesis' remedy:

    - ``"a"``: centroid in the sum of the tracker's bands: weights Σ_bands 10^(−0.4 m_band) over
      ``bands``; one catalogue, positions valid for the summed image, per-band photometry as
      above.
    - ``"b"``: one catalogue per spectral band: weights 10^(−0.4 m_band) in ``band``; call once
      for every band of the tracker (groups near the radius may differ between bands). Option
      c) of §4.3 (centroid in one band, used for all bands; the thesis' ``proc_cat.exe``) is
      this catalogue for one band used alone; the monochrome PROC_CAT is ``"b"`` with the
      instrumental band.

    Args:
        table: stars; magnitudes in ``band`` (and ``bands`` for option a).
        radius_deg: merge radius [deg]; the thesis uses 0.05° (3′).
        colour_option: ``"a"`` or ``"b"`` (above).
        band: weighting band for option b and sorting band for both.
        bands: the tracker's spectral bands for option a.

    Returns:
        (merged catalogue, statistics).
    """
    if colour_option not in COLOUR_OPTIONS:
        raise ValueError(f"colour_option must be one of {COLOUR_OPTIONS}, got {colour_option!r}")
    weight_bands = bands if colour_option == "a" else (band,)
    if not weight_bands:
        raise ValueError("option a needs at least one band")
    weights = sum(np.nan_to_num(_flux(_band_magnitude(table, b)), nan=0.0) for b in weight_bands)
    n = len(table)
    if n == 0:
        return table, MergeStatistics(0, 0, 0, 0, 0, 0)

    label, iterations = _find_groups(table.unit_vectors(), weights, radius_deg)
    merged = _combine(table, label, weights)
    size = np.bincount(label)
    stats = MergeStatistics(
        input_stars=n,
        output_stars=len(size),
        stars_merged=int(size[size > 1].sum()),
        groups_merged=int(np.sum(size > 1)),
        iterations=iterations,
        largest_group=int(size.max()),
    )
    return merged.select(np.argsort(_band_magnitude(merged, band), kind="stable")), stats


def prepare_catalog(
    table: StarTable,
    magnitude_limit: float,
    radius_deg: float = 0.05,
    epoch: float | None = None,
    exclude_multiple: bool = False,
    k_bv: float = 0.0,
    k_vi: float = 0.0,
    colour_option: str = "b",
    bands: tuple[str, ...] = ("B", "V", "I"),
    limit_band: str = "V",
) -> tuple[StarTable, MergeStatistics]:
    """READCAT then PROC_CAT on the whole catalogue, then the magnitude cut (§4.2.1).

    Multiple-star flags, epoch and Eq. (4.1) as in ``read_catalog``; merging
    (``merge_close_stars`` weighted and sorted in the instrumental band "mi") on every star, so
    that faint companions move the photometric centres of bright ones; finally stars fainter
    than ``magnitude_limit`` in ``limit_band`` (combined magnitudes) are dropped. The statistics
    are those of the merge, over the whole catalogue.
    """
    table = readcat_steps(table, epoch, exclude_multiple, k_bv, k_vi)
    merged, stats = merge_close_stars(table, radius_deg, colour_option, INSTRUMENTAL_BAND, bands)
    return merged.select(merged.magnitude(limit_band) <= magnitude_limit), stats
