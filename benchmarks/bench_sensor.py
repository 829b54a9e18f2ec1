"""Benchmark: render + process 1024² star-tracker frames, JAX against numpy/scipy.

    python benchmarks/bench_sensor.py [--frames 16] [--batch 4] [--stars 300] [--quick]

Processing = the thesis pipeline (§6.2 column bias N_sample = 136, N_reject = 8, the §3.6.3
row pass, 32 × 34 background grid less 64, threshold μ + 5σ, 8-connected clusters with
3 ≤ n ≤ 200, centre-of-mass centroids and Eq. 3.8 magnitudes):

- JAX: ``startrack_jax.sensor.processing`` — ``correct_column_bias`` + ``extract_stars``, one
  jit-compiled call per frame, and vmapped over ``--batch`` frames;
- numpy: the same steps with numpy sorts, ``scipy.ndimage.label`` and ``np.bincount`` moments.

Rendering = stars at random pixel positions with V uniform on [2, 5] through the §4.4
STAR-1000 camera (``star1000_camera``, 240 e⁻ column FPN):

- JAX: ``startrack_jax.sensor.render.render_pixels``;
- numpy: an equivalent plain-numpy renderer written here (erf stamps, Poisson shot noise of
  signal + dark current, read noise, pixel/column offsets, ADC rounding and clipping; no PRNU,
  non-linearity or ADC code errors), which does the same per-pixel work.

Reports frames/s of each stage and of render + process, with the compile time apart (the first
call less a steady call), and checks that both pipelines find the same stars on one frame.
--quick: 4 frames, batch 2.
"""

from __future__ import annotations

import argparse
import os
import time

import _report
import jax
import jax.numpy as jnp
import numpy as np
import scipy.ndimage as ndi
from scipy.special import erf

from startrack_jax.sensor.camera import star1000_camera
from startrack_jax.sensor.fixed_pattern import sensor_state
from startrack_jax.sensor.processing import correct_column_bias, extract_stars
from startrack_jax.sensor.rendering import render_pixels

N_SAMPLE, N_REJECT = 136, 8


# ------------------------------------------------------------------ numpy reference pipeline


def np_line_bias(img: np.ndarray, n_sample: int, n_reject: int) -> np.ndarray:
    idx = [int((k + 0.5) * img.shape[0] / n_sample) for k in range(n_sample)]
    return np.sort(img[idx, :], axis=0)[: n_sample - n_reject].mean(axis=0)


def np_process(img: np.ndarray, max_stars: int = 256) -> dict[str, np.ndarray]:
    img = img - np_line_bias(img, N_SAMPLE, N_REJECT)[None, :]
    img = img - np_line_bias(img.T, N_SAMPLE, N_REJECT)[:, None]
    h, w = img.shape
    r = [int((k + 0.5) * h / 32) for k in range(32)]
    c = [int((k + 0.5) * w / 34) for k in range(34)]
    s = np.sort(img[np.ix_(r, c)].ravel())[:-64]
    mu, sig = s.mean(), s.std(ddof=1)
    labels, n = ndi.label(img > mu + 5 * sig, structure=np.ones((3, 3), int))
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    v = img[rows, cols] - mu
    cnt = np.bincount(lab, minlength=n + 1)
    b = np.bincount(lab, v, minlength=n + 1)
    sx = np.bincount(lab, v * cols, minlength=n + 1)
    sy = np.bincount(lab, v * rows, minlength=n + 1)
    ok = np.flatnonzero((cnt >= 3) & (cnt <= 200))[:max_stars]
    return dict(
        x=sx[ok] / b[ok], y=sy[ok] / b[ok], brightness=b[ok], magnitude=-2.5 * np.log10(b[ok])
    )


def np_render(cam, state_np, x, y, v, rng) -> np.ndarray:
    """Plain-numpy frame [ADU]: erf stamps of the active pixel area, Poisson(signal + dark),
    read noise, pixel and column offsets, ADC (no PRNU / non-linearity / code errors)."""
    ny, nx, st = cam.ny, cam.nx, cam.stamp
    sigma = float(cam.psf_sigma_px[0])
    hw = 0.5 * np.sqrt(cam.fill_factor)
    e = np.asarray(cam.electrons_v0())[0] * 10 ** (-0.4 * v)
    signal = np.zeros((ny + st, nx + st))
    k = np.arange(st) - st // 2
    for xi, yi, ei in zip(x, y, e, strict=True):
        cx, cy = int(round(xi)), int(round(yi))
        px = 0.5 * (
            erf((cx + k + hw - xi) / (np.sqrt(2) * sigma))
            - erf((cx + k - hw - xi) / (np.sqrt(2) * sigma))
        )
        py = 0.5 * (
            erf((cy + k + hw - yi) / (np.sqrt(2) * sigma))
            - erf((cy + k - hw - yi) / (np.sqrt(2) * sigma))
        )
        r0, c0 = cy - st // 2 + st // 2, cx - st // 2 + st // 2  # padded frame offset st//2
        signal[r0 : r0 + st, c0 : c0 + st] += ei * np.outer(py, px)
    signal = signal[st // 2 : st // 2 + ny, st // 2 : st // 2 + nx]
    dark, offset, column = state_np
    n = rng.poisson(signal + dark * cam.exposure_s).astype(float)
    n = np.minimum(n, cam.full_well_e) + cam.read_noise_e * rng.standard_normal(n.shape)
    n += offset + column[None, :]
    level = cam.adc_bias_adu + n * cam.conversion_gain_v_e * cam.adu_per_volt
    return np.clip(np.round(level), 0, cam.adc_max)


# ------------------------------------------------------------------ timing helpers


def timed(fn, *args, repeat: int = 1):
    """(result, seconds per call) of ``repeat`` calls after none (caller warms up)."""
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = jax.block_until_ready(fn(*args))
    return out, (time.perf_counter() - t0) / repeat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--stars", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="4 frames, batch 2")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n_frames, batch = (4, 2) if args.quick else (args.frames, args.batch)
    n_frames = max(batch, n_frames - n_frames % batch)

    cam = star1000_camera(column_fpn_e=240.3)
    state = sensor_state(cam, jax.random.PRNGKey(args.seed))
    rng = np.random.default_rng(args.seed)
    pos = [
        (
            rng.uniform(0, cam.nx - 1, args.stars),
            rng.uniform(0, cam.ny - 1, args.stars),
            rng.uniform(2.0, 5.0, args.stars),
        )
        for _ in range(n_frames)
    ]
    keys = [jax.random.PRNGKey(1000 + i) for i in range(n_frames)]

    # --- JAX: render, process (single and batched), fused render + process
    def jax_render(i):
        return render_pixels(cam, *pos[i], keys[i], state).adu[0]

    process = jax.jit(lambda im: extract_stars(correct_column_bias(im, N_SAMPLE, N_REJECT)))
    fused = jax.jit(
        lambda x, y, v, k: extract_stars(
            correct_column_bias(render_pixels(cam, x, y, v, k, state).adu[0], N_SAMPLE, N_REJECT)
        )
    )

    t0 = time.perf_counter()
    frame0 = jax.block_until_ready(jax_render(0))
    c_render = time.perf_counter() - t0
    _, t_render1 = timed(jax_render, 1)
    c_render -= t_render1
    t0 = time.perf_counter()
    jax.block_until_ready(process(frame0))
    c_proc = time.perf_counter() - t0
    _, t1 = timed(process, frame0)
    c_proc -= t1
    frames = jnp.stack([jax_render(i) for i in range(n_frames)])
    t0 = time.perf_counter()
    jax.block_until_ready(process(frames[:batch]))
    c_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(fused(*pos[0], keys[0]))
    c_fused = time.perf_counter() - t0

    t0 = time.perf_counter()
    for i in range(n_frames):
        jax.block_until_ready(jax_render(i))
    t_render = (time.perf_counter() - t0) / n_frames
    t0 = time.perf_counter()
    for i in range(n_frames):
        jax.block_until_ready(process(frames[i]))
    t_proc = (time.perf_counter() - t0) / n_frames
    t0 = time.perf_counter()
    for s in range(0, n_frames, batch):
        jax.block_until_ready(process(frames[s : s + batch]))
    t_proc_b = (time.perf_counter() - t0) / n_frames
    t0 = time.perf_counter()
    for i in range(n_frames):
        jax.block_until_ready(fused(*pos[i], keys[i]))
    t_fused = (time.perf_counter() - t0) / n_frames
    c_batch -= t_proc_b * batch
    c_fused -= t_fused

    # --- numpy
    state_np = (
        np.asarray(state.dark_e_s[0]),
        np.asarray(state.offset_e[0]),
        np.asarray(state.column_e[0]),
    )
    nrng = np.random.default_rng(args.seed + 1)
    t0 = time.perf_counter()
    np_frames = [np_render(cam, state_np, *pos[i], nrng) for i in range(n_frames)]
    tn_render = (time.perf_counter() - t0) / n_frames
    t0 = time.perf_counter()
    for i in range(n_frames):
        np_process(np.asarray(frames[i]))
    tn_proc = (time.perf_counter() - t0) / n_frames
    del np_frames

    # --- the two pipelines agree on one frame
    ref = np_process(np.asarray(frames[0]))
    got = process(frames[0])
    m = np.asarray(got.mask)
    same = len(ref["x"]) == int(m.sum()) and np.allclose(np.asarray(got.x)[m], ref["x"], atol=1e-9)

    fps = lambda t: f"{1 / t:8.1f} frames/s ({1e3 * t:7.1f} ms)"  # noqa: E731
    print(
        f"jax {jax.__version__}, {os.cpu_count()} CPUs, {jax.devices()[0].platform}; "
        f"{cam.nx} x {cam.ny} frames, {args.stars} stars/frame, {n_frames} frames, "
        f"batch {batch}; {int(m.sum())} stars extracted from frame 0, "
        f"numpy == jax: {same}"
    )
    print(
        f"compile: render {c_render:.2f} s, process {c_proc:.2f} s, process batch "
        f"{c_batch:.2f} s, fused render+process {c_fused:.2f} s"
    )
    print(f"render    jax   {fps(t_render)}   numpy {fps(tn_render)}")
    print(f"process   jax   {fps(t_proc)}   numpy {fps(tn_proc)}")
    print(f"process   jax, vmap batch {batch}: {fps(t_proc_b)}")
    print(
        f"render+process  jax fused {fps(t_fused)}   jax separate {fps(t_render + t_proc)}"
        f"   numpy {fps(tn_render + tn_proc)}"
    )
    _report.write(
        "bench_sensor",
        {
            "frame": [cam.nx, cam.ny],
            "stars_per_frame": args.stars,
            "frames": n_frames,
            "numpy_equals_jax": bool(same),
            "ms_per_frame": {
                "render, jax": 1e3 * t_render,
                "render, numpy": 1e3 * tn_render,
                "process, jax": 1e3 * t_proc,
                "process, numpy": 1e3 * tn_proc,
                f"process, jax vmap batch {batch}": 1e3 * t_proc_b,
                "render+process, jax fused": 1e3 * t_fused,
                "render+process, numpy": 1e3 * (tn_render + tn_proc),
            },
            "compile_s": {"render": c_render, "process": c_proc, "fused": c_fused},
        },
    )


if __name__ == "__main__":
    main()
