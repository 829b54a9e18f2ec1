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
from .files import atomic_write, atomic_writer

_PACKAGES = ("startrack-jax", "jax", "jaxlib", "numpy", "scipy", "astropy", "equinox",
             "optimistix", "interpax")


@dataclass
class RunResult:
    """What a runner returns: named scalar quantities, tables (lists of rows) and figures."""

    quantities: dict[str, float]
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)  # name -> matplotlib Figure


def comparison_rows(config: ExperimentConfig, result: RunResult) -> list[dict[str, Any]]:
    """One row per quantity: thesis value (if any), ours, difference, ratio, within tolerance."""
    rows = []
    expected = {e.quantity: e for e in config.expected}
    for e in config.expected:
        ours = result.quantities.get(e.quantity)
        if ours is None:
            rows.append(dict(quantity=e.quantity, thesis=e.value, ours=None, diff=None,
                             ratio=None, agrees=False,
                             note="not computed: unknown quantity (typo in [expected]?)"))
            continue
        rows.append(dict(
            quantity=e.quantity, thesis=e.value, ours=ours, diff=ours - e.value,
            ratio=ours / e.value if e.value else None, agrees=e.agrees(ours), note=e.note,
        ))
    for name, ours in result.quantities.items():
        if name not in expected:
            rows.append(dict(quantity=name, thesis=None, ours=ours, diff=None, ratio=None,
                             agrees=None, note=""))
    return rows


def unknown_quantities(config: ExperimentConfig, result: RunResult) -> list[str]:
    """A message for each ``[expected]`` quantity the run did not compute (a typo in the config,
    or a runner that lost a quantity), with the closest computed names."""
    import difflib

    out = []
    for e in config.expected:
        if e.quantity not in result.quantities:
            close = difflib.get_close_matches(e.quantity, list(result.quantities), n=2)
            hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
            out.append(f"{config.path}: [expected] {e.quantity!r} is not a quantity the "
                       f"{config.kind!r} runner computed{hint}")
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
        changes["checkpoint_dir"] = str(under(out, params.checkpoint_dir,
                                              f"{where}: checkpoint_dir"))
    if "output_root" in names:
        changes["output_root"] = str(out)
    return dataclasses.replace(params, **changes) if changes else params


def format_table(rows: list[dict[str, Any]]) -> str:
    """The printed table "quantity | thesis | ours | ratio or difference | ok"."""
    def num(x):
        if x is None:
            return "—"
        if isinstance(x, float) and (x == 0 or 1e-3 <= abs(x) < 1e5):
            return f"{x:.5g}"
        return f"{x:.4g}" if isinstance(x, float) else str(x)

    header = ("quantity", "thesis", "ours", "ratio", "difference", "ok")
    body = [
        (r["quantity"], num(r["thesis"]), num(r["ours"]), num(r["ratio"]), num(r["diff"]),
         {True: "yes", False: "NO", None: ""}[r["agrees"]])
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
        config_path=config.path, experiment=config.name, kind=config.kind,
        reproduces=config.reproduces, seed=config.seed, quick=quick, params=params,
        versions=versions, python=sys.version.split()[0],
        machine=dict(platform=platform.platform(), processor=platform.machine(),
                     cpu_count=os.cpu_count(), jax_devices=[str(d) for d in jax.devices()]),
        command=" ".join(sys.argv),
        finished=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    )


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item") and getattr(x, "ndim", 1) == 0:
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def write_results(out_dir: Path, rows: list[dict[str, Any]], result: RunResult,
                  prov: dict[str, Any]) -> Path:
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
    payload = dict(comparison=rows, quantities=result.quantities, tables=result.tables,
                   figures=figures, provenance=prov)
    path = out_dir / "result.json"
    atomic_write(path, json.dumps(_jsonable(payload), indent=2))
    return path
