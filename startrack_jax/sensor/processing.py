"""Star-tracker image processing: column/row bias, background, extraction of stars.

Thesis sections implemented (Fialho 2017):

- ``correct_column_bias``: §6.2 column-bias estimate from ``N_sample`` pixels per column with the
  ``N_reject`` brightest rejected, then (§3.6.3) the same for rows;
- ``estimate_background``: §3.6.3 background from a 32 × 34 grid of samples less the 64
  brightest, threshold μ_bkg + 5 σ_bkg;
- ``extract_stars``: §3.6.3 8-connected clusters of lit pixels with 3 ≤ n ≤ 200, centre-of-mass
  centroids (Eq. 3.3–3.7) and observed magnitudes (Eq. 3.8), padded to ``max_stars``;
- the §4.4 window centroid and the pixelated-PSF centroid bound live in ``centroids``.

Conventions: images are ``(rows, cols)`` arrays in ADU (any real dtype; computed in float64),
or ``(B, rows, cols)`` batches. Pixel ``(i, j)`` (row i, column j) has its centre at
``x = j, y = i``, so a pixel spans ``[j - 1/2, j + 1/2]`` (the convention of
``scipy.ndimage.center_of_mass`` and of ``sep``). All kernels jit-compile with fixed shapes;
capacities are explicit and every truncation sets an overflow flag.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .segmentation import compact_indices, lit_pixel_components

__all__ = [
    "Background",
    "BiasCorrection",
    "Stars",
    "correct_column_bias",
    "estimate_background",
    "extract_stars",
    "line_bias",
    "sample_positions",
    "trimmed_mean",
]


# --------------------------------------------------------------------------- validation


def _as_image(image: ArrayLike, name: str = "image") -> Array:
    """float64 array of shape (h, w) or (B, h, w); ValueError otherwise."""
    a = jnp.asarray(image)
    if a.ndim not in (2, 3):
        raise ValueError(f"{name} must be (rows, cols) or (B, rows, cols), got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} is empty: shape {a.shape}")
    if not (
        jnp.issubdtype(a.dtype, jnp.floating)
        or jnp.issubdtype(a.dtype, jnp.integer)
        or a.dtype == bool
    ):
        raise ValueError(f"{name} must be real-valued, got dtype {a.dtype}")
    return a.astype(jnp.float64)


def sample_positions(length: int, n_sample: int) -> tuple[int, ...]:
    """``n_sample`` regularly spaced indices covering ``range(length)``: ⌊(k + ½)·length/n⌋.

    The thesis (§6.2, §3.6.3) samples "at regular intervals" / "with uniform spacing, covering the
    whole image" without the exact offsets; centring each sample in its interval is our choice.
    """
    if not 1 <= n_sample <= length:
        raise ValueError(f"need 1 <= n_sample <= {length} (line length), got {n_sample}")
    return tuple(int((k + 0.5) * length / n_sample) for k in range(n_sample))


# --------------------------------------------------------------------------- §6.2 bias


def _check_bias_args(n_along: int, n_sample: int, n_reject: int) -> None:
    if n_reject < 0:
        raise ValueError(f"n_reject must be >= 0, got {n_reject}")
    if n_reject >= n_sample:
        raise ValueError(f"n_reject ({n_reject}) must be < n_sample ({n_sample}) (§6.2)")
    sample_positions(n_along, n_sample)  # range check


def line_bias(
    image: ArrayLike,  # (..., rows, cols): checked in the body (Raises)
    n_sample: int,
    n_reject: int,
    axis: int = -2,
) -> Float[Array, "... n"]:
    """§6.2 bias estimate of every column (``axis=-2``, sampling along rows) or row (``axis=-1``).

    For each column, ``n_sample`` pixels at regular intervals along the column
    (``sample_positions``) are sorted, the ``n_reject`` brightest dropped, and the mean of the
    remaining ``n_sample - n_reject`` is the column's bias [ADU].

    Returns:
        ``(..., cols)`` column biases for ``axis=-2``, ``(..., rows)`` row biases for ``axis=-1``.
    """
    image = _as_image(image)
    axis = axis % image.ndim
    if axis not in (image.ndim - 2, image.ndim - 1):
        raise ValueError(f"axis must be -2 (columns) or -1 (rows), got {axis}")
    _check_bias_args(image.shape[axis], n_sample, n_reject)
    return _line_bias(image, n_sample, n_reject, axis)


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _line_bias(image: Array, n_sample: int, n_reject: int, axis: int) -> Array:
    idx = jnp.asarray(sample_positions(image.shape[axis], n_sample))
    return trimmed_mean(jnp.take(image, idx, axis=axis), n_reject, axis)


def trimmed_mean(
    sample: Float[ArrayLike, "..."], n_reject: int, axis: int = -1
) -> Float[Array, "..."]:
    """Mean along ``axis`` of ``sample`` without its ``n_reject`` largest entries (static).

    For few rejections (≤ 16) the largest entries are removed one at a time (the first entry
    equal to the max, masked), which on XLA's CPU backend is ≈ 12× faster than sorting 136 values
    per column; otherwise it sorts. (The first maximal entry is found as the argmax of
    ``s == max``: an argmax over the floats themselves takes 2.5× as long.)
    """
    n = sample.shape[axis]
    s = jnp.moveaxis(sample, axis, -1)
    if n_reject > 16:
        return jnp.mean(jnp.sort(s, axis=-1)[..., : n - n_reject], axis=-1)
    total = jnp.sum(s, axis=-1)
    removed = jnp.zeros_like(total)
    pos = jnp.arange(n)
    for _ in range(n_reject):
        largest = jnp.max(s, axis=-1, keepdims=True)
        removed = removed + largest[..., 0]
        k = jnp.argmax(s == largest, axis=-1)
        s = jnp.where(pos == k[..., None], -jnp.inf, s)
    return (total - removed) / (n - n_reject)


class BiasCorrection(NamedTuple):
    """``correct_column_bias(..., return_bias=True)``: the corrected image [ADU], the column
    biases ``(..., cols)`` and the row biases ``(..., rows)`` (zeros without the row pass)."""

    image: Float[Array, "... rows cols"]
    column_bias: Float[Array, "... cols"]
    row_bias: Float[Array, "... rows"]


def correct_column_bias(
    image: ArrayLike,  # (..., rows, cols): checked in the body (Raises)
    n_sample: int = 136,
    n_reject: int = 8,
    *,
    rows: bool = True,
    return_bias: bool = False,
) -> Float[Array, "... rows cols"] | BiasCorrection:
    """Remove column bias (§6.2) and then row bias (§3.6.3) estimated from the image itself.

    Column pass (§6.2): for each column j, ``n_sample`` pixels sampled at regular intervals along
    the column, the ``n_reject`` brightest rejected (hot pixels, stars), the mean of the rest
    subtracted from the whole column. Row pass (§3.6.3, "removes row bias on the resulting image
    using the same method"): the same along each row of the column-corrected image, with the
    same ``n_sample`` and ``n_reject``.

    As in the thesis, the estimate is subtracted as is, so the corrected background sits near
    zero (slightly above: dropping the brightest samples biases the estimate low); subtract the
    background (``estimate_background``) before photometry, as ``extract_stars`` does.

    Args:
        image: ``(rows, cols)`` or ``(B, rows, cols)`` raw frame(s) [ADU].
        n_sample: samples per column (and per row); ``1 <= n_sample <= rows`` (and ``cols``).
            The thesis used 136 on a 1024 × 1024 frame (§6.3).
        n_reject: brightest samples dropped, ``0 <= n_reject < n_sample``; thesis: 8.
        rows: also run the row pass (the §3.6.3 pipeline); ``False`` = §6.2 alone.
        return_bias: also return the estimated biases.

    Returns:
        The corrected image (float64, same shape), or a ``BiasCorrection`` if ``return_bias``.

    Raises:
        ValueError: wrong ndim, empty image, ``n_reject >= n_sample``, ``n_reject < 0`` or
            ``n_sample`` outside ``[1, line length]``.
    """
    image = _as_image(image)
    _check_bias_args(image.shape[-2], n_sample, n_reject)
    if rows:
        _check_bias_args(image.shape[-1], n_sample, n_reject)
    out, col, row = _correct(image, n_sample, n_reject, rows)
    return BiasCorrection(out, col, row) if return_bias else out


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _correct(image: Array, n_sample: int, n_reject: int, rows: bool):
    col = _line_bias(image, n_sample, n_reject, image.ndim - 2)
    out = image - col[..., None, :]
    if rows:
        row = _line_bias(out, n_sample, n_reject, image.ndim - 1)
        out = out - row[..., :, None]
    else:
        row = jnp.zeros(image.shape[:-1])
    return out, col, row


# --------------------------------------------------------------------------- §3.6.3 background


class Background(NamedTuple):
    """Background statistics of a frame (§3.6.3), each a scalar (or ``(B,)``) in ADU:
    ``mean`` μ_bkg, ``std`` σ_bkg and ``threshold`` μ_bkg + k σ_bkg."""

    mean: Float[Array, "..."]
    std: Float[Array, "..."]
    threshold: Float[Array, "..."]


def estimate_background(
    image: Float[ArrayLike, "... rows cols"],
    grid: tuple[int, int] = (32, 34),
    n_drop: int = 64,
    k_sigma: float | ArrayLike = 5.0,
) -> Background:
    """§3.6.3 background level, noise and detection threshold from a sparse grid of samples.

    ``grid = (n_r, n_c)`` samples on uniformly spaced rows × columns (``sample_positions``) —
    32 × 34 = 1088 in the thesis — the ``n_drop`` brightest removed (hot or lit pixels; 64 in
    the thesis, leaving 1024), and the mean μ and sample standard deviation σ (ddof = 1; the
    thesis does not say) of the rest give the threshold μ + kσ (k = 5 in the thesis).

    Note: dropping the brightest 64/1088 = 5.9 % of pure Gaussian noise truncates it at
    +1.57 σ, so σ_bkg ≈ 0.89 σ_noise and μ_bkg ≈ μ − 0.12 σ_noise (truncated-normal moments):
    the "5σ" threshold is about 4.3 σ of the true noise above its mean. This is the thesis'
    estimator as described, kept as is.

    Args:
        image: ``(rows, cols)`` or ``(B, rows, cols)`` [ADU].
        grid: samples per column and per row, each within the image size.
        n_drop: brightest samples dropped, ``0 <= n_drop <= n_r·n_c - 2``.
        k_sigma: threshold in units of σ_bkg (may be traced).

    Raises:
        ValueError: wrong ndim, empty image, a grid larger than the image, bad ``n_drop``.
    """
    image = _as_image(image)
    n_r, n_c = (int(g) for g in grid)
    if not (1 <= n_r <= image.shape[-2] and 1 <= n_c <= image.shape[-1]):
        raise ValueError(
            f"background grid {grid} (rows, cols) must fit in the image {image.shape[-2:]}"
        )
    if not 0 <= n_drop <= n_r * n_c - 2:
        raise ValueError(f"n_drop must be in [0, {n_r * n_c - 2}] for grid {grid}, got {n_drop}")
    return _background(image, (n_r, n_c), int(n_drop), jnp.asarray(k_sigma, jnp.float64))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _background(image: Array, grid: tuple[int, int], n_drop: int, k_sigma: Array) -> Background:
    ri = jnp.asarray(sample_positions(image.shape[-2], grid[0]))
    ci = jnp.asarray(sample_positions(image.shape[-1], grid[1]))
    sample = image[..., ri[:, None], ci[None, :]].reshape(*image.shape[:-2], -1)
    keep = jnp.sort(sample, axis=-1)[..., : sample.shape[-1] - n_drop]  # 1088 values: cheap
    mu = jnp.mean(keep, axis=-1)
    sigma = jnp.std(keep, axis=-1, ddof=1)
    return Background(mu, sigma, mu + k_sigma * sigma)


# --------------------------------------------------------------------------- §3.6.3 extraction


class Stars(NamedTuple):
    """Stars extracted from one frame (leading ``(B,)`` for a batch), padded to ``max_stars``.

    Per-star arrays (shape ``(max_stars,)``; zero where ``mask`` is false), in raster order of
    each cluster's first pixel (the thesis' scan order):

    Attributes:
        x, y: centre-of-mass centroid [pixels] (x = column, y = row; Eq. 3.6, 3.7).
        brightness: B = Σ (b_i − b_R) over the cluster [ADU] (Eq. 3.3).
        magnitude: m_obs = −2.5 log10(B / B_ref) (Eq. 3.8).
        n_pixels: pixels in the cluster.
        peak: brightest pixel value minus b_R [ADU].
        first_pixel: linear index ``row * cols + col`` of the cluster's first pixel.
        mask: valid entries.
        n_stars: clusters with ``min_pixels <= n <= max_pixels`` found (may exceed
            ``max_stars``; then only the first ``max_stars`` are returned).
        n_clusters: all clusters found, any size.
        n_lit: pixels above the threshold.
        overflow: ``n_stars > max_stars`` or ``n_lit > max_lit_pixels``: the output is
            incomplete.
        background: the ``Background`` used (b_R = its mean).
        iterations: segmentation label-propagation iterations.
    """

    x: Float[Array, "... n"]
    y: Float[Array, "... n"]
    brightness: Float[Array, "... n"]
    magnitude: Float[Array, "... n"]
    n_pixels: Int[Array, "... n"]
    peak: Float[Array, "... n"]
    first_pixel: Int[Array, "... n"]
    mask: Bool[Array, "... n"]
    n_stars: Int[Array, "..."]
    n_clusters: Int[Array, "..."]
    n_lit: Int[Array, "..."]
    overflow: Bool[Array, "..."]
    background: Background
    iterations: Int[Array, "..."]


def extract_stars(
    image: ArrayLike,  # checked in the body, with a message naming the problem
    *,
    max_stars: int = 256,
    max_lit_pixels: int = 16384,
    min_pixels: int = 3,
    max_pixels: int = 200,
    grid: tuple[int, int] = (32, 34),
    n_drop: int = 64,
    k_sigma: float | ArrayLike = 5.0,
    b_ref: float | ArrayLike = 1.0,
    bias: tuple[int, int] | None = None,
    threshold: float | ArrayLike | None = None,
) -> Stars:
    """The §3.6.3 star extractor: (bias) → background → threshold → clusters → centroids.

    1. optionally ``correct_column_bias(image, *bias)`` (the thesis pipeline, §3.6.3/§6.2);
    2. ``estimate_background`` → b_R = μ_bkg and the threshold μ_bkg + k σ_bkg (or the given
       ``threshold``);
    3. lit pixels (value > threshold) grouped into 8-connected clusters; clusters with fewer than
       ``min_pixels`` (hot pixels) or more than ``max_pixels`` (extended objects) rejected;
    4. per cluster, B = Σ (b_i − b_R) (Eq. 3.3), S_x = Σ x_i (b_i − b_R) (Eq. 3.4),
       S_y = Σ y_i (b_i − b_R) (Eq. 3.5), x_c = S_x / B (Eq. 3.6), y_c = S_y / B (Eq. 3.7),
       m_obs = −2.5 log10(B / B_ref) (Eq. 3.8).

    Args:
        image: ``(rows, cols)`` or ``(B, rows, cols)`` [ADU].
        max_stars: output capacity (static).
        max_lit_pixels: capacity of the lit-pixel list of the segmentation (static); 16384 is
            1.6 % of a 1024² frame, above a star field's "much less than 1 %" (§6.4).
        min_pixels, max_pixels: accepted cluster sizes (thesis: 3 and 200).
        grid, n_drop, k_sigma: background estimator (``estimate_background``).
        b_ref: reference brightness B_ref of Eq. 3.8 [ADU] (the magnitude zero point:
            m_obs = 0 at B = B_ref).
        bias: ``(n_sample, n_reject)`` to correct column and row bias first, or ``None``.
        threshold: an absolute threshold [ADU] replacing μ_bkg + kσ_bkg (b_R stays μ_bkg).

    Returns:
        ``Stars``.

    Raises:
        ValueError: bad image or parameters (see ``correct_column_bias``,
            ``estimate_background``), ``min_pixels < 1`` or ``max_pixels < min_pixels``.
    """
    image = _as_image(image)
    if bias is not None:
        image = correct_column_bias(image, *bias)
    if min_pixels < 1 or max_pixels < min_pixels:
        raise ValueError(f"need 1 <= min_pixels <= max_pixels, got {min_pixels}, {max_pixels}")
    if max_stars < 1 or max_lit_pixels < 1:
        raise ValueError("max_stars and max_lit_pixels must be >= 1")
    bkg = estimate_background(image, grid, n_drop, k_sigma)
    thr = (
        bkg.threshold
        if threshold is None
        else jnp.broadcast_to(jnp.asarray(threshold, jnp.float64), bkg.threshold.shape)
    )
    fn = _extract_batch if image.ndim == 3 else _extract_single
    return fn(
        image,
        bkg,
        thr,
        jnp.asarray(b_ref, jnp.float64),
        int(max_stars),
        int(max_lit_pixels),
        int(min_pixels),
        int(max_pixels),
    )


def _extract_one(
    image: Array,
    bkg: Background,
    thr: Array,
    b_ref: Array,
    max_stars: int,
    cap: int,
    min_pixels: int,
    max_pixels: int,
) -> Stars:
    h, w = image.shape
    lit = lit_pixel_components(image > thr, cap)
    b_r = bkg.mean
    v = jnp.where(lit.valid, image.reshape(-1)[jnp.minimum(lit.index, h * w - 1)] - b_r, 0.0)
    seg = lit.label  # padding slots carry label == cap: dropped by num_segments
    count = jax.ops.segment_sum(lit.valid.astype(jnp.int32), seg, num_segments=cap)
    b = jax.ops.segment_sum(v, seg, num_segments=cap)  # Eq. 3.3
    s_x = jax.ops.segment_sum(lit.col * v, seg, num_segments=cap)  # Eq. 3.4
    s_y = jax.ops.segment_sum(lit.row * v, seg, num_segments=cap)  # Eq. 3.5
    peak = jax.ops.segment_max(v, seg, num_segments=cap)
    is_root = lit.valid & (lit.label == jnp.arange(cap))
    good = is_root & (count >= min_pixels) & (count <= max_pixels)
    slot, n_stars = compact_indices(good, max_stars)
    mask = jnp.arange(max_stars) < n_stars
    slot = jnp.where(mask, slot, 0)
    bs = jnp.where(mask, b[slot], 1.0)
    x = jnp.where(mask, s_x[slot] / bs, 0.0)  # Eq. 3.6
    y = jnp.where(mask, s_y[slot] / bs, 0.0)  # Eq. 3.7
    mag = jnp.where(mask, -2.5 * jnp.log10(bs / b_ref), 0.0)  # Eq. 3.8
    return Stars(
        x=x,
        y=y,
        brightness=jnp.where(mask, bs, 0.0),
        magnitude=mag,
        n_pixels=jnp.where(mask, count[slot], 0),
        peak=jnp.where(mask, peak[slot], 0.0),
        first_pixel=jnp.where(mask, lit.index[slot], 0),
        mask=mask,
        n_stars=n_stars,
        n_clusters=jnp.sum(is_root, dtype=jnp.int32),
        n_lit=lit.n_lit,
        overflow=(n_stars > max_stars) | lit.overflow,
        background=bkg,
        iterations=lit.iterations,
    )


_extract_single = jax.jit(_extract_one, static_argnums=(4, 5, 6, 7))
_extract_batch = jax.jit(
    jax.vmap(_extract_one, in_axes=(0, 0, 0, None, None, None, None, None)),
    static_argnums=(4, 5, 6, 7),
)


# --------------------------------------------------------------------------- §4.4 window
