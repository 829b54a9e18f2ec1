"""``startrack solve IMAGE... [--fov DEG | --fov-range LO HI] [--json] [--plot DIR]``.

Without ``--json`` one readable line per image; with it exactly one JSON object per image per
line with the keys file, status ("solved" / "not_solved" / "mirror_image"), ra_deg, dec_deg,
roll_deg, fov_deg (horizontal), n_matches, false_match_probability, rmse_arcsec, time_s (null
where not solved). Exit status 0 when every image was read and processed, whatever was
solved; 2 when an image could not be read (its line says "not_solved"; the reason goes to
stderr) or an argument is wrong. Databases are cached under ``--cache`` (default
``$STARTRACK_CACHE`` or ``~/.cache/startrack-jax``; ``--cache none`` keeps nothing).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
from pathlib import Path

from .errors import UsageError


def current_epoch() -> float:
    """Today as a Julian year, to 0.01 yr (the catalogue epoch of a frame of unknown date)."""
    now = dt.datetime.now(dt.UTC)
    start = dt.datetime(now.year, 1, 1, tzinfo=dt.UTC)
    return round(now.year + (now - start).total_seconds() / (365.25 * 86400), 2)


def add_parser(sub) -> None:
    """The ``solve`` subcommand's arguments."""
    p = sub.add_parser(
        "solve",
        help="solve real frames: attitude, WCS (image -> stars -> "
        "identification -> verification -> refinement)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("images", nargs="+", help="TIFF, PNG, JPEG or FITS frames")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--fov", type=float, help="horizontal field of view [deg], roughly (±5 %%)")
    g.add_argument(
        "--fov-range",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="horizontal field of view unknown within [LO, HI] deg",
    )
    p.add_argument("--json", action="store_true", help="one JSON object per image per line")
    p.add_argument("--plot", metavar="DIR", help="write an overlay PNG per solved image here")
    p.add_argument(
        "--epoch",
        type=float,
        default=None,
        help="epoch of the frames [Julian yr] for proper motion (default: today)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=1e-9,
        help="accept only a false-match probability below this (default 1e-9)",
    )
    p.add_argument("--cache", default=None, help="database cache folder, or 'none'")
    p.add_argument(
        "--extractor",
        choices=("mesh", "thesis"),
        default="mesh",
        help="star extraction: mesh background (real frames; default) or the "
        "thesis' flat-background extractor (§3.6.3)",
    )


def _check(args) -> None:
    if args.fov is not None and not (math.isfinite(args.fov) and 0 < args.fov < 180):
        raise UsageError(f"--fov must be in (0, 180) degrees, got {args.fov}")
    if args.fov is not None and args.fov >= 120:
        raise UsageError(f"--fov {args.fov}: fields of 120 degrees or more are not supported")
    if args.fov_range is not None:
        lo, hi = args.fov_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi < 120):
            raise UsageError(f"--fov-range LO HI needs 0 < LO < HI < 120 degrees, got {lo} {hi}")
    if not 0 < args.threshold <= 1:
        raise UsageError(f"--threshold must be in (0, 1], got {args.threshold}")
    if args.epoch is not None and not (math.isfinite(args.epoch) and 1000 < args.epoch < 3000):
        raise UsageError(f"--epoch must be a Julian year in (1000, 3000), got {args.epoch}")
    if args.plot is not None:
        plot = Path(args.plot)
        if plot.exists() and not plot.is_dir():
            raise UsageError(f"--plot {plot}: exists and is not a folder")


def run(args) -> int:
    """Run ``startrack solve``."""
    _check(args)
    from .solve import ImageError, SolverConfig, read_image, solve_image, solver_databases

    config = SolverConfig(threshold=args.threshold)
    epoch = current_epoch() if args.epoch is None else args.epoch
    cache = False if args.cache == "none" else args.cache
    databases: dict[tuple[int, int], list] = {}
    failed = 0
    for name in args.images:
        try:
            frame = read_image(name)
        except ImageError as err:
            print(f"startrack: error: {err}", file=sys.stderr)
            failed += 1
            _print(args, name, None)
            continue
        shape = frame.pixels.shape
        if shape not in databases:
            kw = (
                {"fov_deg": args.fov}
                if args.fov is not None
                else {"fov_range_deg": tuple(args.fov_range)}
            )
            databases[shape] = solver_databases(shape, epoch=epoch, cache_dir=cache, **kw)
        solution = solve_image(
            frame.pixels, databases[shape], config, frame.saturation, args.extractor
        )
        _print(args, name, solution)
        if args.plot is not None and solution.solved:
            from .solve.overlay import save_overlay

            out = Path(args.plot)
            out.mkdir(parents=True, exist_ok=True)
            save_overlay(
                frame.pixels, solution, databases[shape], out / (Path(name).stem + "_solution.png")
            )
    return 2 if failed else 0


def _print(args, name: str, solution) -> None:
    if solution is None:
        from .solve.solution import SUMMARY_KEYS

        line = {"file": name, "status": "not_solved", **dict.fromkeys(SUMMARY_KEYS)}
    else:
        line = solution.summary(name)
    if args.json:
        print(json.dumps(line), flush=True)
    elif line["status"] == "solved":
        print(
            f"{name}: solved RA {line['ra_deg']:.4f} Dec {line['dec_deg']:.4f} roll "
            f"{line['roll_deg']:.3f} deg, FOV {line['fov_deg']:.4f} deg, "
            f'{line["n_matches"]} stars, RMSE {line["rmse_arcsec"]:.1f}", false-match '
            f"probability {line['false_match_probability']:.1e}, "
            f"{1e3 * line['time_s']:.0f} ms",
            flush=True,
        )
    else:
        why = f" ({solution.reason})" if solution is not None and solution.reason else ""
        print(f"{name}: {line['status']}{why}", flush=True)


__all__ = ["add_parser", "current_epoch", "run"]
