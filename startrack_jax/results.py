"""Experiment results: the comparison table, provenance and the ``results/<name>/`` folder."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import math
import os
import platform
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import ExperimentConfig
from .expected import Expected
from .files import atomic_write, atomic_writer

_PACKAGES = (
    "startrack-jax",
    "jax",
    "jaxlib",
    "numpy",
    "scipy",
    "astropy",
    "equinox",
    "optimistix",
    "interpax",
)


@dataclass
class RunResult:
    """What a runner returns: named scalar quantities, tables (lists of rows) and figures."""

    quantities: dict[str, float]
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)  # name -> matplotlib Figure


def comparison_rows(config: ExperimentConfig, result: RunResult) -> list[dict[str, Any]]:
    """One row per quantity: the thesis value (if any), ours, their ratio and difference, and
    the row's ``status`` (``row_status``), with the entry's reason, tolerance and, for a
    binomial entry, z, our number of trials and the 95 % upper limit of a zero-event rate."""
    rows = []
    expected = {e.quantity: e for e in config.expected}
    for e in config.expected:
        c = e.compare(result.quantities)
        computed = e.quantity in result.quantities
        rows.append(
            dict(
                quantity=e.quantity,
                thesis=e.value,
                ours=c.ours,
                diff=c.ours - e.value if c.ours is not None else None,
                ratio=c.ours / e.value if c.ours is not None and e.value else None,
                status=row_status(e, c.within, computed),
                within=c.within,
                z=c.z,
                n=c.n,
                upper_limit=c.upper_limit,
                reason=e.reason,
                tolerance=e.tolerance_text(),
                why=e.why,
                note=e.note
                if computed or e.status == "not reproduced"
                else "not computed: unknown quantity (typo in [expected]?)",
            )
        )
    for name, ours in result.quantities.items():
        if name not in expected:
            rows.append(
                dict(
                    quantity=name,
                    thesis=None,
                    ours=ours,
                    diff=None,
                    ratio=None,
                    status=None,
                    within=None,
                    z=None,
                    n=None,
                    upper_limit=None,
                    reason="",
                    tolerance="",
                    why="",
                    note="",
                )
            )
    return rows


#: Row statuses: an ``agree`` entry ``agrees`` or ``fails`` (out of tolerance, or not a
#: finite number); ``differs`` and ``not reproduced`` repeat the entry's stated status.
ROW_STATUSES = ("agrees", "fails", "undecided", "differs", "not reproduced", "not computed")


def row_status(e: Expected, within: bool | None, computed: bool) -> str:
    """The status of one ``[expected]`` row (``ROW_STATUSES``); "not computed" is a quantity
    the run did not produce although the entry claims it (a typo, reported as an error);
    "undecided" an ``agree`` entry the run cannot test (ours or its σ not finite: e.g. a quick
    run with no event yet, or no swept value qualifying), which is reported, not failed."""
    if e.status == "not reproduced":
        return "not reproduced"
    if not computed:
        return "not computed"
    if e.status == "differs":
        return "differs"
    if within is None:
        return "undecided"
    return "agrees" if within else "fails"


def unknown_quantities(config: ExperimentConfig, result: RunResult) -> list[str]:
    """A message for each ``[expected]`` quantity the run did not compute (a typo in the config,
    or a runner that lost a quantity), with the closest computed names; entries marked
    ``not reproduced`` may be absent."""
    import difflib

    out = []
    for e in config.expected:
        if e.quantity not in result.quantities and e.status != "not reproduced":
            close = difflib.get_close_matches(e.quantity, list(result.quantities), n=2)
            hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
            out.append(
                f"{config.path}: [expected] {e.quantity!r} is not a quantity the "
                f"{config.kind!r} runner computed{hint}"
            )
    return out


def place_outputs(params: Any, out: Path, where: str) -> Any:
    """``params`` with every folder it writes moved under the run's ``--out`` folder: a
    non-empty ``checkpoint_dir`` must be a relative path and becomes ``out/checkpoint_dir``;
    an ``output_root`` field is set to ``out`` (for runners that read other configs'
    checkpoints). Raises ``UsageError`` for an absolute or escaping ``checkpoint_dir``."""
    import dataclasses

    from .files import under

    if not dataclasses.is_dataclass(params):
        return params
    names = {f.name for f in dataclasses.fields(params)}
    changes: dict[str, str] = {}
    if "checkpoint_dir" in names and params.checkpoint_dir:
        changes["checkpoint_dir"] = str(
            under(out, params.checkpoint_dir, f"{where}: checkpoint_dir")
        )
    if "output_root" in names:
        changes["output_root"] = str(out)
    return dataclasses.replace(params, **changes) if changes else params


def format_number(x: Any) -> str:
    """A number as the tables print it: 5 significant digits in [1e-3, 1e5), else 4 in
    scientific notation; None as "—"."""
    if x is None:
        return "—"
    if isinstance(x, float) and (x == 0 or 1e-3 <= abs(x) < 1e5):
        return f"{x:.5g}"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def format_ours(row: dict[str, Any]) -> str:
    """Our value, or "< limit (95 %)" for a binomial rate with zero events."""
    if row.get("upper_limit") is not None:
        return f"< {row['upper_limit']:.2g} (95 %)"
    return format_number(row["ours"])


def format_check(row: dict[str, Any]) -> str:
    """What the tolerance was tested on: z for a binomial entry, else the difference."""
    if row.get("z") is not None:
        return f"z = {row['z']:+.2f}"
    return format_number(row["diff"])


def format_table(rows: list[dict[str, Any]]) -> str:
    """The printed table "quantity | thesis | ours | ratio | difference or z | status"."""
    header = ("quantity", "thesis", "ours", "ratio", "difference or z", "status")
    body = [
        (
            r["quantity"],
            format_number(r["thesis"]),
            format_ours(r),
            "—" if r.get("upper_limit") is not None else format_number(r["ratio"]),
            format_check(r),
            {"fails": "FAILS", None: ""}.get(r["status"], r["status"]),
        )
        for r in rows
    ]
    widths = [max(len(str(c)) for c in col) for col in zip(header, *body, strict=True)]
    line = lambda cells: " | ".join(str(c).ljust(w) for c, w in zip(cells, widths, strict=True))  # noqa: E731
    return "\n".join([line(header), "-+-".join("-" * w for w in widths), *map(line, body)])


def provenance(config: ExperimentConfig, params: dict[str, Any], quick: bool) -> dict[str, Any]:
    """Resolved config, seed, package versions and machine, for the result JSON."""
    import jax

    versions = {}
    for pkg in _PACKAGES:
        try:
            versions[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            versions[pkg] = None
    return dict(
        config_path=config.path,
        experiment=config.name,
        kind=config.kind,
        reproduces=config.reproduces,
        seed=config.seed,
        quick=quick,
        params=params,
        versions=versions,
        python=sys.version.split()[0],
        machine=dict(
            platform=platform.platform(),
            processor=platform.machine(),
            cpu_count=os.cpu_count(),
            jax_devices=[str(d) for d in jax.devices()],
        ),
        command=" ".join(sys.argv),
        finished=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    )


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars as Python numbers, tuples as lists, non-finite floats as text."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if hasattr(x, "item") and getattr(x, "ndim", 1) == 0:
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def write_results(
    out_dir: Path, rows: list[dict[str, Any]], result: RunResult, prov: dict[str, Any]
) -> Path:
    """Write ``result.json`` and one PNG per figure into ``out_dir``; return the JSON path.

    Every file is written atomically under a unique temporary name (``files.atomic_writer``):
    an interrupted run, or two runs writing at once, never leave a half-written file, and a
    symlink planted at a temporary name is never followed. Figure names must be plain file
    names.
    """
    import matplotlib.pyplot as plt

    from .files import plain_name

    out_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, fig in result.figures.items():
        plain_name(name, "figure name")
        with atomic_writer(out_dir / f"{name}.png") as fh:
            fig.savefig(fh, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)  # a reproduce run makes dozens of figures: free each once saved
        figures.append(f"{name}.png")
    payload = dict(
        comparison=rows,
        quantities=result.quantities,
        tables=result.tables,
        figures=figures,
        provenance=prov,
    )
    path = out_dir / "result.json"
    atomic_write(path, json.dumps(jsonable(payload), indent=2))
    return path
