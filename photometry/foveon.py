"""Foveon X3 F13 stacked-photodiode bands b, g, r (§3.6.6, Figs 3.9–3.10).

The thesis used QE curves measured by the manufacturer, which are not public. Here the three
stacked layers are built physically: a photon of wavelength λ entering the silicon is absorbed at
depth z with density α(λ) e^(−α z), so the layer between depths z_i and z_(i+1) collects

    QE_i(λ) = η [exp(−α(λ) z_i) − exp(−α(λ) z_(i+1))]

with α(λ) the absorption coefficient of intrinsic silicon at 300 K (Green 2008, Table 1) and η a
collection efficiency. The thesis' optics model is kept: flat transmission on 400–1000 nm, none
outside. The energy response is QE × transmission × λ, peak-normalised (as for photon tables).

Default collection boundaries: the X3 photodiode junctions sit at ≈ 0.2, 0.6 and 2.0 µm (Lyon &
Hubel 2002; Gilblom et al. 2003); a carrier is collected by the nearest junction, so the layers are
split at the midpoints 0.4 and 1.3 µm, and the red layer collects down to an assumed 5 µm
(epitaxial thickness). Using the junction depths themselves as boundaries (0.2/0.6/2.0) gives
much bluer bands (b−r with 0.73× the power of B−V instead of the thesis' ≈ 0.9×). The boundaries
are adjustable and differentiable: fit them to measured curves or optimise them with ``jax.grad``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from importlib import resources
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .constants import NANOMETRE
from .passbands import Passband, passband_from_table, read_curve_file
from .units import NumberLike, plain_value, value_in

FOVEON_BANDS = ("b", "g", "r")
DEFAULT_BOUNDARIES_UM = (0.0, 0.4, 1.3, 5.0)  # top of b, b|g, g|r, bottom of r [µm]
OPTICS_RANGE_NM = (400.0, 1000.0)  # flat optics transmission (§3.6.6)


@cache
def silicon_absorption() -> tuple[np.ndarray, np.ndarray]:
    """Green (2008) absorption coefficient of Si at 300 K: (wavelength [m], α [m⁻¹])."""
    path = resources.files("photometry") / "data" / "silicon_absorption_green2008.csv"
    curve = read_curve_file(path)
    return curve.columns["wavelength_nm"] * NANOMETRE, curve.columns["alpha_per_cm"] * 100.0


def layer_quantum_efficiency(
    wavelength: Float[ArrayLike, " n"] | Sequence[float],
    boundaries_um: Float[ArrayLike, " 4"] | Sequence[float] = DEFAULT_BOUNDARIES_UM,
    efficiency: float | ArrayLike = 1.0,
) -> Float[Array, "n 3"]:
    """QE of the b, g, r layers, shape ``(n, 3)``, at ``wavelength`` [m] (shape ``(n,)``) for
    layer ``boundaries_um`` [µm] (shape ``(4,)``: top of b, b|g, g|r, bottom of r); both also
    as length Quantities. ``efficiency``: collection efficiency η, dimensionless.

    α(λ) is interpolated log-linearly in the Green (2008) table (it spans 5 decades).
    Differentiable in ``boundaries_um`` and ``efficiency``.
    """
    wavelength = value_in(wavelength, "m", "wavelength")
    boundaries_um = value_in(boundaries_um, "um", "boundaries_um")
    efficiency = plain_value(efficiency, "efficiency")
    wl_tab, alpha_tab = silicon_absorption()
    log_alpha = jnp.interp(jnp.asarray(wavelength), wl_tab, np.log(alpha_tab))
    alpha = jnp.exp(log_alpha)[:, None]
    z = jnp.asarray(boundaries_um) * 1e-6
    survive = jnp.exp(-alpha * z[None, :])  # fraction reaching each boundary
    return efficiency * (survive[:, :-1] - survive[:, 1:])


def foveon_passbands(
    boundaries_um: Float[ArrayLike, " 4"] | Sequence[float] = DEFAULT_BOUNDARIES_UM,
    step_nm: float | ArrayLike = 10.0,
) -> dict[str, Passband]:
    """The Foveon b, g, r energy responses for layer ``boundaries_um`` [µm] (Fig. 3.10).

    Knots every ``step_nm`` [nm] on the optics range 400–1000 nm; the response is 0 outside.
    Both arguments also as length Quantities. Traceable: ``jax.grad`` of any photometric
    quantity with respect to the boundaries works.
    """
    step_nm = float(value_in(step_nm, "nm", "step_nm"))
    lo, hi = OPTICS_RANGE_NM
    wl = np.arange(lo, hi + 0.5 * step_nm, step_nm) * NANOMETRE
    qe = layer_quantum_efficiency(wl, boundaries_um)
    energy = qe * wl[:, None]  # photon → energy response (× λ)
    energy = energy / jnp.max(energy, axis=0)
    grid = jnp.asarray(wl)
    return {name: Passband(grid, energy[:, i], name) for i, name in enumerate(FOVEON_BANDS)}


def passbands_from_qe_table(
    path: str | Path, optics_range_nm: NumberLike | None = OPTICS_RANGE_NM
) -> dict[str, Passband]:
    """b, g, r passbands from a user's measured QE table (CSV with columns wavelength, b, g, r).

    The file needs ``# wavelength_unit:`` metadata (see ``read_curve_file``); QE is a photon
    response. Rows outside ``optics_range_nm`` [nm] (a pair, or a length Quantity pair) are
    dropped (flat optics window, §3.6.6); ``None`` keeps them all. Register the result as a
    camera with ``register_bands(passbands_from_qe_table(path), replace=True)``.
    """
    if optics_range_nm is not None:
        optics_range_nm = tuple(np.asarray(value_in(optics_range_nm, "nm", "optics_range_nm")))
    curve = read_curve_file(path)
    missing = [b for b in FOVEON_BANDS if b not in curve.columns]
    if missing:
        raise ValueError(f"{path}: QE table lacks columns {missing}")
    wl = curve.wavelength_m()
    keep = np.ones_like(wl, dtype=bool)
    if optics_range_nm is not None:
        keep = (wl >= optics_range_nm[0] * NANOMETRE) & (wl <= optics_range_nm[1] * NANOMETRE)
    return {
        b: passband_from_table(wl[keep], curve.columns[b][keep], "photon", b) for b in FOVEON_BANDS
    }
