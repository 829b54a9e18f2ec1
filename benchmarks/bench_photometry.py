"""Benchmark: B, V, I black-body magnitudes (and B−V, V−I) for many temperatures.

    python benchmarks/bench_photometry.py [--n 100000] [--repeat 5]

Compares, on this machine:
  * photometry (JAX, jit): Gauss–Legendre on the pchip knots, compile time reported apart;
  * the same quadrature (same nodes and weights) in plain numpy;
  * speclite's vectorised ``FilterResponse.convolve_with_array`` on a 1 Å grid (its normal use);
and the accuracy of each against a float64 reference: trapezoid on a 0.1 Å grid.
"""

from __future__ import annotations

import argparse
import time

import _report
import jax
import numpy as np

import photometry as ph

BANDS = ("B", "V", "I")
H, C, K = 6.62607015e-34, 299_792_458.0, 1.380649e-23


def timed(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def numpy_magnitudes(system, t):
    nodes, weights = np.asarray(system.nodes), np.asarray(system.weights)
    x = H * C / (nodes[None] * K * t[:, None, None])
    m = 2 * np.pi * H * C**2 / nodes[None] ** 5 / np.expm1(x)
    flux = np.sum(m * weights[None], axis=-1)
    return -2.5 * (np.log10(flux) - np.asarray(system.log_reference_flux))


def grid_magnitudes(system, t, step_m, chunk=2000):
    """Trapezoid on a uniform grid of the pchip curve (reference when step is fine)."""
    out = np.empty((len(t), len(BANDS)))
    for j, name in enumerate(BANDS):
        band = ph.passband(name)
        lo, hi = float(band.wavelength[0]), float(band.wavelength[-1])
        grid = np.arange(lo, hi + step_m / 2, step_m)
        r = np.asarray(band(grid))
        for s in range(0, len(t), chunk):
            tt = t[s : s + chunk, None]
            exitance = 2 * np.pi * H * C**2 / grid**5 / np.expm1(H * C / (grid * K * tt))
            flux = np.trapezoid(exitance * r, grid, axis=1)
            out[s : s + chunk, j] = -2.5 * (np.log10(flux) - float(system.log_reference_flux[j]))
    return out


def speclite_magnitudes(system, t, chunk=2000):
    import speclite.filters
    from astropy import units as u

    out = np.empty((len(t), len(BANDS)))
    for j, name in enumerate(BANDS):
        band = ph.passband(name)
        lo, hi = float(band.wavelength[0]), float(band.wavelength[-1])
        grid = np.linspace(lo, hi, int(round((hi - lo) / 1e-10)) + 1)
        resp = np.array(band.photon_response(grid))
        resp[0] = resp[-1] = 0.0
        filt = speclite.filters.FilterResponse(
            grid * 1e10 * u.AA, resp, meta=dict(group_name="bench", band_name=name)
        )
        # photon-weighted ∫ f λ R_ph dλ ∝ ∫ f R_E dλ; calibrate the constant on one temperature
        wl_aa = grid * 1e10
        scale = None
        for s in range(0, len(t), chunk):
            tt = t[s : s + chunk, None]
            f = 2 * np.pi * H * C**2 / grid**5 / np.expm1(H * C / (grid * K * tt))
            conv = np.asarray(filt.convolve_with_array(wl_aa, f, photon_weighted=True))
            if scale is None:
                ref = grid_magnitudes(system, t[:1], 1e-10)[0, j]
                scale = ref + 2.5 * np.log10(conv[0])
            out[s : s + chunk, j] = scale - 2.5 * np.log10(conv)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--n-reference", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    t = rng.uniform(2000.0, 30000.0, args.n)
    system = ph.photometric_system(BANDS)
    print(
        f"{args.n} temperatures, bands {BANDS}, {system.nodes.shape[1]} nodes/band; "
        f"{jax.devices()[0].platform}, {jax.local_device_count()} device(s)"
    )

    t_jax = jax.numpy.asarray(t)
    t0 = time.perf_counter()
    jax.block_until_ready(ph.system_magnitudes(system, t_jax))
    first = time.perf_counter() - t0
    t_run, m_jax = timed(
        lambda: jax.block_until_ready(ph.system_magnitudes(system, t_jax)), args.repeat
    )
    m_jax = np.asarray(m_jax)
    print(
        f"photometry (jax, jit)       : {t_run:8.4f} s   (first call incl. compile {first:.3f} s)"
    )

    t_np, m_np = timed(lambda: numpy_magnitudes(system, t), max(1, args.repeat // 2))
    print(f"same quadrature, numpy      : {t_np:8.4f} s   ratio {t_np / t_run:6.1f}x")

    n_sl = min(args.n, 20_000)
    t_sl, m_sl = timed(lambda: speclite_magnitudes(system, t[:n_sl]), 1)
    t_sl *= args.n / n_sl
    print(
        f"speclite convolve, 1 Å grid : {t_sl:8.4f} s   ratio {t_sl / t_run:6.1f}x"
        f"   ({n_sl} temperatures timed, scaled)"
    )

    k = min(args.n_reference, args.n)
    ref = grid_magnitudes(system, t[:k], 0.1e-10)
    colours = lambda m: np.stack([m[:, 0] - m[:, 1], m[:, 1] - m[:, 2]], axis=1)  # noqa: E731
    for label, m in (("jax", m_jax[:k]), ("numpy", m_np[:k]), ("speclite", m_sl[:k])):
        err = np.max(np.abs(m - ref))
        cerr = np.max(np.abs(colours(m) - colours(ref)))
        print(
            f"max |Δm| vs 0.1 Å reference ({k} T): {label:8s} {err:.2e} mag (B−V, V−I: {cerr:.2e})"
        )
    print(
        f"target: ≤ 0.1 s per 1e5 temperatures at ≤ 1e-5 mag -> "
        f"{t_run * 1e5 / args.n:.3f} s, {np.max(np.abs(m_jax[:k] - ref)):.1e} mag"
    )
    _report.write(
        "bench_photometry",
        {
            "temperatures": args.n,
            "bands": list(BANDS),
            "seconds": {"jax": t_run, "numpy": t_np, "speclite (scaled)": t_sl},
            "first_call_s": first,
            "max_abs_error_mag_vs_0.1A": {
                label: float(np.max(np.abs(m - ref)))
                for label, m in (("jax", m_jax[:k]), ("numpy", m_np[:k]), ("speclite", m_sl[:k]))
            },
        },
    )


if __name__ == "__main__":
    main()
