"""The ``startrack`` command: run experiment configs, report the reproduction, bound, solve.

Usage (also the ``--help`` text, ``DESCRIPTION``)::

    startrack list [--experiments DIR]
    startrack run experiments/<name>.toml [--quick] [--out DIR]
    startrack reproduce [--quick] [--out DIR] [--experiments DIR]
    startrack report [--results DIR|JSON ...] [--write FILE] [--readme FILE]
    startrack bound --diameter 0.05 --exposure 0.2 [--fov 20 --ra 0 --dec 90] [--catalog hip2]
    startrack solve IMAGE... [--fov DEG | --fov-range LO HI] [--json] [--plot DIR]

Exit status: 0; 1 when an ``agree`` thesis value fails its tolerance (``run``, ``reproduce``,
``report``); 2 for a user's mistake (one line ``startrack: error: ...``) or an ``[expected]``
quantity the run did not compute; 130 when interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import json
import sys
import time
from pathlib import Path

from . import cli_solve, report
from .config import load_config, parse_params
from .cores import pin_to_one_core
from .errors import UsageError
from .files import writable_dir
from .results import (
    comparison_rows,
    format_table,
    place_outputs,
    provenance,
    unknown_quantities,
    write_results,
)

DEFAULT_EXPERIMENTS = Path("experiments")
DESCRIPTION = """Star-tracker science after Fialho (2017): run the thesis' experiments and compare
with its values, bound a tracker design, solve real frames.

  startrack list                         the experiments and the thesis item of each
  startrack run experiments/NAME.toml    one experiment (--quick: small, fast settings)
  startrack reproduce [--quick]          all of them, then results/REPRODUCTION.md
  startrack report --results DIR         the report again from saved results (no recomputing)
  startrack bound --diameter D --exposure T     Cramer-Rao attitude bound (ch. 7)
  startrack solve IMAGE...               attitude and WCS of real frames

Exit status: 0 ok; 1 a thesis value marked 'agree' is outside its tolerance; 2 a usage error."""


def run_experiment(
    path: str | Path,
    quick: bool = False,
    out: str | Path = "results",
    scheduler: str | None = None,
    workers: int | None = None,
) -> dict:
    """Run one config: compute, print the comparison table, write ``out/<name>/``.

    Returns the comparison rows, the path of the result JSON, the ``[expected]``
    quantities the run did not compute (typos) and the parsed config. Everything that can be
    checked beforehand is: the config, ``[params]`` with and without ``[quick]``, and that
    ``out/<name>/`` is writable.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .runners import RUNNERS

    config = load_config(path)
    if config.kind not in RUNNERS:
        raise UsageError(f"{path}: unknown kind {config.kind!r}; known {sorted(RUNNERS)}")
    params_cls, runner = RUNNERS[config.kind]
    parse_params(params_cls, config.params, where=f"{path} [params]")  # even if [quick] overrides
    resolved = config.resolved_params(quick)
    params = parse_params(params_cls, resolved, where=str(path))
    params = place_outputs(params, Path(out), str(path))  # checkpoint folders under --out
    if scheduler or workers:
        names = {f.name for f in dataclasses.fields(params)}
        if not {"scheduler", "workers"} <= names:
            raise UsageError(
                f"{path}: --scheduler/--workers: this experiment ({config.kind}) "
                "does not run on Dask"
            )
        params = dataclasses.replace(params, scheduler=scheduler or "", workers=workers or 0)
    out_dir = writable_dir(Path(out) / config.name)  # before computing, not after
    start = time.perf_counter()
    result = runner(params, config.seed)
    elapsed = time.perf_counter() - start
    rows = comparison_rows(config, result)
    unknown = unknown_quantities(config, result)
    print(f"\n== {config.name}: {config.reproduces}{'  (quick)' if quick else ''}")
    print(format_table(rows))
    prov = provenance(config, resolved, quick) | {"run_seconds": elapsed}
    json_path = write_results(out_dir, rows, result, prov)
    print(f"-> {json_path}  ({elapsed:.1f} s)")
    for message in unknown:
        print(f"startrack: error: {message}", file=sys.stderr)
    return dict(rows=rows, json=json_path, unknown=unknown, config=config)


def _configs(folder: str | Path) -> list[Path]:
    configs = sorted(Path(folder).glob("*.toml"))
    if not configs:
        raise UsageError(f"no experiment configs (*.toml) in {folder}")
    return configs


def _list(args: argparse.Namespace) -> int:
    """``startrack list``: every config's name, thesis item and path."""
    configs = [load_config(p) for p in _configs(args.experiments)]
    width = max(len(c.name) for c in configs)
    for c in configs:
        print(f"{c.name.ljust(width)}  {c.reproduces}  ({c.path})")
    return 0


def _failures(records: list[dict]) -> list[str]:
    return [
        f"{rec['name']}: {r['quantity']}"
        for rec in records
        for r in rec["rows"]
        if r["status"] == "fails"
    ]


def _finish(records: list[dict], report_path: Path, header: dict, unknown: int) -> int:
    """Write the report, print the summary and the failures; the exit status."""
    json_path = report.write_report(report_path, records, header)
    print(f"\n{report.summary_line(records)}")
    failures = _failures(records)
    for f in failures:
        print(f"  FAILS: {f}")
    print(f"-> {report_path}, {json_path}")
    return 2 if unknown else 1 if failures else 0


def _reproduce(args: argparse.Namespace) -> int:
    """``startrack reproduce``: run every config, then write the report into ``--out``."""
    paths = _configs(args.experiments)
    for p in paths:  # a broken config fails before hours of computing, not after
        load_config(p)
    records, unknown = [], 0
    for k, path in enumerate(paths, 1):
        print(f"\n[{k}/{len(paths)}] {path.stem}", flush=True)
        done = run_experiment(path, args.quick, args.out)
        unknown += len(done["unknown"])
        saved = json.loads(done["json"].read_text(encoding="utf-8"))
        records.append(report.experiment_record(done["config"], done["rows"], saved))
    header = _header(paths, time.strftime("%Y-%m-%d"), " ".join(["startrack", *sys.argv[1:]]))
    return _finish(records, Path(args.out) / "REPRODUCTION.md", header, unknown)


def _report(args: argparse.Namespace) -> int:
    """``startrack report``: the comparison redone from ``--results``' saved quantities."""
    from .results import RunResult, comparison_rows

    paths = _configs(args.experiments)
    sources = [Path(s) for s in args.results or ["results"]]
    opened = {s: report.open_source(s) for s in sources}  # each read once, in order
    records, finished = [], []
    for path in paths:
        config = load_config(path)
        saved, stale = report.choose_saved(config, opened)
        for source in stale:
            print(
                f"startrack: {source}: {config.name}'s saved result is stale (its [params] "
                "or seed changed): not used",
                file=sys.stderr,
            )
        if saved is None:
            raise UsageError(
                f"no current saved result for {path} in {', '.join(map(str, sources))}; run "
                f"`startrack run {path} --out DIR` and add `--results DIR`"
            )
        quantities = {k: float(v) for k, v in saved["quantities"].items()}
        finished.append(saved["provenance"]["finished"][:10])
        rows = comparison_rows(config, RunResult(quantities))
        records.append(report.experiment_record(config, rows, saved))
    header = _header(paths, max(finished), report.REGENERATE)
    write = Path(args.write) if args.write else sources[0] / "REPRODUCTION.md"
    status = _finish(records, write, header, 0)
    if args.readme:
        readme = Path(args.readme)
        try:
            text = report.replace_readme_table(
                readme.read_text(encoding="utf-8"), report.readme_table(records)
            )
        except ValueError as err:
            raise UsageError(f"{readme}: {err}") from None
        readme.write_text(text, encoding="utf-8")
        print(f"-> {readme} (experiments table)")
    return status


def _header(paths: list[Path], finished: str, command: str) -> dict:
    return dict(finished=finished, config_hash=report.config_hash(paths), command=command)


def _version() -> str:
    try:
        return importlib.metadata.version("startrack-jax")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="startrack",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"startrack {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    lst = sub.add_parser("list", help="the experiment configs and the thesis item of each")
    run = sub.add_parser("run", help="run one experiment config")
    run.add_argument(
        "config",
        metavar="CONFIG",
        help="an experiment config file, e.g. experiments/table_5_3_v01_position.toml"
        " (startrack list shows them all)",
    )
    run.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address: Monte Carlo chunks run on that cluster",
    )
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="run Monte Carlo chunks on a local Dask cluster of N processes",
    )
    rep = sub.add_parser(
        "reproduce",
        help="run every config, then write REPRODUCTION.md (and reproduction.json) into --out",
    )
    rpt = sub.add_parser(
        "report",
        help="write REPRODUCTION.md again from saved results "
        "(compared with the current configs, nothing recomputed)",
    )
    rpt.add_argument(
        "--results",
        action="append",
        help="an earlier run's --out folder, or a reproduction.json; repeat to combine (per "
        "experiment the first full result, else the first quick one; default: results)",
    )
    rpt.add_argument(
        "--write",
        default=None,
        help="report file (default: RESULTS/REPRODUCTION.md); the JSON goes beside it",
    )
    rpt.add_argument(
        "--readme", default=None, help="also regenerate the experiments table of this README"
    )
    for p in (lst, rep, rpt):
        p.add_argument(
            "--experiments",
            default=str(DEFAULT_EXPERIMENTS),
            help="folder of experiment configs (default: experiments)",
        )
    for p in (run, rep):
        p.add_argument("--quick", action="store_true", help="small, fast settings")
        p.add_argument("--out", default="results", help="results folder (default: results)")
    bnd = sub.add_parser("bound", help="Cramér-Rao attitude bound of a tracker design (ch. 7)")
    bnd.add_argument("--diameter", type=float, required=True, help="aperture diameter D [m]")
    bnd.add_argument("--exposure", type=float, required=True, help="exposure time t [s]")
    bnd.add_argument(
        "--catalog", default="hip2", help="hip2 (default), gaia, hip_main, tycho2, 2mass"
    )
    bnd.add_argument("--path", default=None, help="catalogue file(s) for hip_main/tycho2/2mass")
    bnd.add_argument("--magnitude", default=None, help="band giving C (default per catalogue)")
    bnd.add_argument("--colour", default=None, help="colour giving T, e.g. B-V ('none': fixed T)")
    bnd.add_argument(
        "--fov",
        type=float,
        default=None,
        help="square FOV full width [deg]; omit for the ideal 4π tracker",
    )
    bnd.add_argument("--ra", type=float, default=0.0, help="boresight RA [deg]")
    bnd.add_argument("--dec", type=float, default=90.0, help="boresight Dec [deg]")
    bnd.add_argument("--roll", type=float, default=0.0, help="roll about the boresight [deg]")
    bnd.add_argument("--t-min", type=float, default=2000.0, help="temperature clamp [K]")
    bnd.add_argument("--t-max", type=float, default=30000.0, help="temperature clamp [K]")
    cli_solve.add_parser(sub)
    args = parser.parse_args(argv)

    try:
        if args.command == "bound":
            return _bound(args)
        if args.command == "solve":
            return cli_solve.run(args)
        if args.command == "list":
            return _list(args)
        if args.command in ("run", "reproduce") and not getattr(args, "workers", None):
            pin_to_one_core()  # one process per core (cores module docstring)
        if args.command == "run":
            done = run_experiment(args.config, args.quick, args.out, args.scheduler, args.workers)
            failed = any(r["status"] == "fails" for r in done["rows"])
            return 2 if done["unknown"] else 1 if failed else 0
        if args.command == "report":
            return _report(args)
        return _reproduce(args)
    except _USER_ERRORS as err:  # a user's mistake: one line, no traceback (a bug keeps its)
        print(f"startrack: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("startrack: interrupted (finished checkpoint chunks are kept)", file=sys.stderr)
        return 130


# What main reports as one line with exit status 2: validation failures (UsageError, raised by
# the config parser, the catalogue readers, the checkpoint loader, the argument checks) and the
# operating system's refusals for the paths the user named.
_USER_ERRORS = (
    UsageError,
    FileNotFoundError,
    PermissionError,
    IsADirectoryError,
    NotADirectoryError,
)


_CATALOG_PHOTOMETRY = {
    "hip2": ("V", "B-V"),
    "hip_main": ("V", "B-V"),
    "gaia": ("G", "none"),
    "tycho2": ("VT", "BT-VT"),
    "2mass": ("J", "J-H"),
}


def _bound(args: argparse.Namespace) -> int:
    """``startrack bound``: θ_rms,min and G for a tracker of diameter D and exposure t."""
    import numpy as np

    import bound

    from .catalog import catalog_chunks

    magnitude, colour, colour_arg = _check_bound_args(args)
    model = bound.StarModel(magnitude, colour, args.t_min, args.t_max)
    vectors, fisher, used, total = [], [], 0, 0
    for chunk in catalog_chunks(args.catalog, args.path):
        try:
            t, c, ok = bound.star_parameters(chunk, model)
        except KeyError as err:  # the catalogue lacks the band or colour asked for
            raise UsageError(f"--magnitude/--colour: {err.args[0]}") from None
        total += len(chunk)
        used += int(ok.sum())
        vectors.append(chunk.unit_vectors()[ok])
        fisher.append(np.asarray(bound.centroid_fisher(t[ok], c[ok], args.diameter, args.exposure)))
    if used == 0:
        raise UsageError(
            f"catalogue {args.catalog}: none of its {total} stars has a finite "
            f"{magnitude} magnitude and {colour_arg} colour"
        )
    r, f = np.concatenate(vectors), np.concatenate(fisher)
    if args.fov is None:
        theta = float(bound.theta_rms(bound.attitude_fisher(r, f)))
        where = "ideal spherical tracker (4π sr)"
    else:
        th, n = bound.fov_bound(
            r,
            f,
            (np.deg2rad(args.ra), np.deg2rad(args.dec)),
            fov=np.deg2rad(args.fov),
            roll=np.deg2rad(args.roll),
        )
        theta, where = (
            float(th[0]),
            (f"{args.fov:g}° square FOV at RA {args.ra:g}°, Dec {args.dec:g}°: {int(n[0])} stars"),
        )
        if not np.isfinite(theta):
            raise UsageError(
                f"{where}: too few stars to determine an attitude "
                "(θ_rms,min is unbounded); widen --fov or point elsewhere"
            )
    g = theta * args.diameter**2 * args.exposure**0.5  # Eq. 7.23
    print(
        f"catalogue {args.catalog}: {used} of {total} stars usable "
        f"({magnitude}, {colour_arg}; T clamped to {args.t_min:g}-{args.t_max:g} K)"
    )
    print(where)
    print(f"D = {args.diameter:g} m, t = {args.exposure:g} s")
    print(f"theta_rms,min = {theta:.4g} rad = {np.rad2deg(theta) * 3600:.4g} arcsec")
    print(f"G = theta D^2 t^1/2 = {g:.4g} rad m^2 s^1/2")
    return 0


def _check_bound_args(args: argparse.Namespace) -> tuple[str, tuple[str, str] | None, str]:
    """Refuse bad ``startrack bound`` arguments before any catalogue is read; return
    (magnitude band, colour pair or None, colour as given)."""
    import math

    import photometry as ph

    def finite(name: str, lo: float, hi: float, open_lo: bool = False) -> None:
        x = getattr(args, name.lstrip("-").replace("-", "_"))
        if not (math.isfinite(x) and (x > lo if open_lo else x >= lo) and x <= hi):
            bracket = "(" if open_lo else "["
            raise UsageError(f"{name} must be a number in {bracket}{lo:g}, {hi:g}], got {x!r}")

    finite("--diameter", 0, 1e3, open_lo=True)
    finite("--exposure", 0, 1e6, open_lo=True)
    finite("--ra", 0, 360)
    finite("--dec", -90, 90)
    finite("--roll", -360, 360)
    finite("--t-min", 0, 1e6, open_lo=True)
    finite("--t-max", 0, 1e6, open_lo=True)
    if args.fov is not None:
        finite("--fov", 0, 180, open_lo=True)
    if args.t_min >= args.t_max:
        raise UsageError(f"--t-min ({args.t_min:g} K) must be below --t-max ({args.t_max:g} K)")
    if args.catalog not in _CATALOG_PHOTOMETRY:
        raise UsageError(
            f"unknown catalogue {args.catalog!r}; known {', '.join(_CATALOG_PHOTOMETRY)}"
        )
    if args.path is not None and args.catalog != "2mass":
        for part in args.path.split(","):
            if not Path(part).is_file():
                raise UsageError(f"--path {part!r}: no such file")
    mag_default, colour_default = _CATALOG_PHOTOMETRY[args.catalog]
    magnitude = args.magnitude or mag_default
    colour_arg = args.colour or colour_default
    colour = None if colour_arg.lower() == "none" else tuple(colour_arg.split("-"))
    if colour is not None and (len(colour) != 2 or not all(colour)):
        raise UsageError(f"--colour must look like B-V, got {colour_arg!r}")
    known = set(ph.band_names())
    for band in (magnitude, *(colour or ())):
        if band not in known:
            raise UsageError(
                f"unknown band {band!r} (in --magnitude/--colour); known {', '.join(sorted(known))}"
            )
    return magnitude, colour, colour_arg


if __name__ == "__main__":
    sys.exit(main())
