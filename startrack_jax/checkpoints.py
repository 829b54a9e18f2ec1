"""Monte Carlo checkpoints you can trust: checksummed, validated chunks, a source-derived
fingerprint and a lock on the folder (RELIABILITY.md).

- Every chunk file holds ``sha256``: the SHA-256 of its canonical JSON (sorted keys, compact)
  without that key. ``load_chunk`` checks it, then the fingerprint and scene range, that the
  counts are exactly ``COUNT_KEYS`` as non-negative integers that add up (scenes = scored +
  truncated + overflow; scored = Σ statuses; identified = success + error > 1° + non-finite),
  that the histogram has one non-negative integer per bin summing to the identified scenes
  with a finite error, and that ``seconds`` is finite and ≥ 0.
- Policy for a bad chunk: the run stops with ``CheckpointError`` naming the file and the
  problem (delete that file to have it recomputed); nothing is summed from it and no other
  chunk is touched. A chunk of another run (fingerprint) is refused the same way.
- Runners whose unit of work is not such a chunk (the false-match calibration) write named
  *records* (``record_payload``/``load_record``): the same checksum, fingerprint and policy;
  the runner checks what its data must hold.
- ``source_fingerprint``: SHA-256 over the source of every module of this project that the
  given root modules import, directly or not (found by parsing their ``import`` statements,
  so it does not depend on what else a process happened to import), plus the versions of
  jax, jaxlib and numpy. Editing any of them (the scoring in ``montecarlo`` included) gives a
  new fingerprint, so chunks of old code are refused rather than mixed in.
- ``folder_lock``: an exclusive ``fcntl.flock`` on ``<folder>/.lock`` (opened with
  ``O_NOFOLLOW``; it holds the owner's PID for the message). A second run on the same folder
  fails at once with ``CheckpointError``; the kernel drops the lock when its process dies, so
  a killed run never leaves a stale lock behind.
"""

from __future__ import annotations

import ast
import contextlib
import fcntl
import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UsageError
from .files import atomic_write

PROJECT_PACKAGES = ("startrack_jax", "bound", "photometry")
_VERSIONED = ("jax", "jaxlib", "numpy")


class CheckpointError(UsageError):
    """A checkpoint folder or file that cannot be used (names the file and the problem)."""


# ----------------------------------------------------------------------------- chunks


def _canonical(payload: dict[str, Any]) -> bytes:
    return json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()


def chunk_payload(
    fingerprint: str,
    start: int,
    stop: int,
    counts: dict[str, int],
    histogram: np.ndarray,
    seconds: float,
) -> dict[str, Any]:
    """The JSON object of a chunk file, with its ``sha256``."""
    body = dict(
        fingerprint=fingerprint,
        start=int(start),
        stop=int(stop),
        counts={k: int(v) for k, v in counts.items()},
        histogram=[int(x) for x in histogram],
        seconds=float(seconds),
    )
    return body | {"sha256": hashlib.sha256(_canonical(body)).hexdigest()}


def write_chunk(path: Path, payload: dict[str, Any]) -> None:
    """Write a chunk's or a record's payload atomically (``files.atomic_write``)."""
    atomic_write(path, json.dumps(payload))


def _corrupt(path: Path, reason: str) -> CheckpointError:
    return CheckpointError(
        f"{path}: corrupt or foreign checkpoint chunk: {reason} (delete the file to recompute it)"
    )


def _verified_body(path: Path, fingerprint: str, keys: set[str]) -> dict[str, Any]:
    """A checkpoint file's JSON object without its ``sha256``, after the checks every kind of
    checkpoint shares: readable JSON, checksum, exactly ``keys`` + fingerprint, this run's
    fingerprint."""
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError) as err:
        raise _corrupt(path, f"unreadable ({err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("sha256"), str):
        raise _corrupt(path, "no sha256")
    body = {k: v for k, v in data.items() if k != "sha256"}
    if hashlib.sha256(_canonical(body)).hexdigest() != data["sha256"]:
        raise _corrupt(path, "checksum mismatch")
    if set(body) != keys | {"fingerprint"}:
        raise _corrupt(path, f"keys {sorted(body)}")
    if body["fingerprint"] != fingerprint:
        raise _corrupt(path, "it belongs to another run (fingerprint)")
    return body


def record_payload(fingerprint: str, name: str, data: Any) -> dict[str, Any]:
    """The JSON object of a named checkpoint record (any JSON ``data``), with its ``sha256``:
    for runners whose unit of work is not a Monte Carlo chunk of ``COUNT_KEYS``."""
    body = dict(fingerprint=fingerprint, name=name, data=data)
    return body | {"sha256": hashlib.sha256(_canonical(body)).hexdigest()}


def load_record(path: Path, fingerprint: str, name: str, check: Callable[[Any], str | None]) -> Any:
    """The ``data`` of a record file, after the shared checks (checksum, fingerprint), that it
    is the record ``name`` and that ``check(data)`` finds nothing wrong (it returns the reason,
    or None).

    Raises:
        CheckpointError: naming ``path``, for any failed check.
    """
    body = _verified_body(path, fingerprint, {"name", "data"})
    if body["name"] != name:
        raise _corrupt(path, f"it holds {body['name']!r}, not {name!r}")
    reason = check(body["data"])
    if reason is not None:
        raise _corrupt(path, reason)
    return body["data"]


def _is_count(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def load_chunk(
    path: Path, fingerprint: str, start: int, stop: int, count_keys: Sequence[str], n_bins: int
) -> tuple[dict[str, int], np.ndarray, float]:
    """(counts, histogram, seconds) of a chunk file, validated (module docstring).

    Raises:
        CheckpointError: naming ``path``, for any failed check.
    """

    def bad(reason: str) -> CheckpointError:
        return _corrupt(path, reason)

    body = _verified_body(path, fingerprint, {"start", "stop", "counts", "histogram", "seconds"})
    if (body["start"], body["stop"]) != (start, stop):
        raise bad(f"scenes {body['start']}-{body['stop']}, file name says {start}-{stop}")
    c, h, seconds = body["counts"], body["histogram"], body["seconds"]
    if not isinstance(c, dict) or set(c) != set(count_keys):
        raise bad("count names differ from this version's")
    wrong = [k for k, v in c.items() if not _is_count(v)]
    if wrong:
        raise bad(f"counts {wrong} are not non-negative integers")
    if not isinstance(h, list) or len(h) != n_bins or not all(_is_count(x) for x in h):
        raise bad(f"histogram is not {n_bins} non-negative integers")
    if (
        isinstance(seconds, bool)
        or not isinstance(seconds, int | float)
        or not math.isfinite(seconds)
        or seconds < 0
    ):
        raise bad(f"seconds = {seconds!r}")
    statuses = sum(v for k, v in c.items() if k.startswith("status_"))
    checks = (
        (c["scenes"] == stop - start, "scenes differ from the chunk's range"),
        (
            c["scenes"] == c["scored"] + c["truncated"] + c["overflow"],
            "scenes != scored + truncated + overflow",
        ),
        (c["scored"] == statuses, "scored != sum of statuses"),
        (
            c["status_identified"] == c["success"] + c["error_gt_1deg"] + c["attitude_nonfinite"],
            "identified != success + error > 1 deg + non-finite",
        ),
        (c["error_gt_30deg"] <= c["error_gt_1deg"], "error > 30 deg exceeds error > 1 deg"),
        (
            sum(h) == c["status_identified"] - c["attitude_nonfinite"],
            "histogram total != identified scenes with a finite error",
        ),
        (
            c["stars_identified"] == c["stars_correct"] + c["stars_incorrect"],
            "stars identified != correct + incorrect",
        ),
    )
    for ok, reason in checks:
        if not ok:
            raise bad(reason)
    return c, np.asarray(h, np.int64), float(seconds)


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest's JSON object (``CheckpointError`` naming it if unreadable)."""
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"{path}: unreadable Monte Carlo manifest ({err})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: the Monte Carlo manifest is not a JSON object")
    return data


def open_folder(out: Path, fingerprint: str, info: dict[str, Any]) -> dict[tuple[int, int], Path]:
    """Check the manifest of a checkpoint folder against ``fingerprint`` (or write one with
    ``info``); return its chunk files by scene range. Call under ``folder_lock``."""
    manifest = out / "manifest.json"
    if manifest.exists():
        old = read_manifest(manifest)
        if old.get("fingerprint") != fingerprint:
            raise CheckpointError(
                f"{out} holds a Monte Carlo run with another setup or seed, "
                f"or older code ({old.get('label', '')!r}, seed "
                f"{old.get('seed')}); "
                "use another folder or delete it"
            )
    else:
        atomic_write(manifest, json.dumps(dict(fingerprint=fingerprint) | info))
    existing = {}
    for p in out.glob("chunk_*.json"):
        parts = p.stem.split("_")
        if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
            existing[(int(parts[1]), int(parts[2]))] = p
    return existing


def chunk_name(start: int, stop: int) -> str:
    return f"chunk_{start:010d}_{stop:010d}.json"


def plan(
    existing: dict[tuple[int, int], Path], n: int, chunk: int
) -> list[tuple[int, int, Path | None]]:
    """Non-overlapping cover of [0, n): chunks on disk where one starts at the current scene
    (the longest that ends ≤ n), else a new chunk up to the next multiple of ``chunk``, the
    next chunk on disk or n."""
    by_start: dict[int, tuple[int, Path]] = {}
    for (s, e), p in existing.items():
        if e <= n and (s not in by_start or e > by_start[s][0]):
            by_start[s] = (e, p)
    starts = sorted(by_start)
    out, pos = [], 0
    while pos < n:
        if pos in by_start:
            e, p = by_start[pos]
            out.append((pos, e, p))
            pos = e
            continue
        nxt = next((s for s in starts if s > pos), n)
        stop = min(nxt, (pos // chunk + 1) * chunk, n)
        out.append((pos, stop, None))
        pos = stop
    return out


# ----------------------------------------------------------------------------- fingerprint


def _imports(name: str, source: str, is_package: bool) -> set[str]:
    """Project modules named by the import statements of module ``name``."""
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = (
                importlib.util.resolve_name("." * node.level + (node.module or ""), package)
                if node.level
                else node.module or ""
            )
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)  # maybe submodules
    return {m for m in found if m.split(".")[0] in PROJECT_PACKAGES}


def _source(name: str) -> tuple[str, bool] | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    is_package = spec.submodule_search_locations is not None
    return Path(spec.origin).read_text(encoding="utf-8"), is_package


def module_closure(roots: Iterable[str]) -> dict[str, str]:
    """Module name → source for ``roots`` and every project module they import (and the
    packages above them), transitively."""
    seen: dict[str, str] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        found = _source(name)
        if found is None:
            continue
        source, is_package = found
        seen[name] = source
        parts = name.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]
        todo += sorted(_imports(name, source, is_package))
    return seen


@functools.lru_cache(maxsize=16)
def source_fingerprint(roots: tuple[str, ...]) -> str:
    """SHA-256 of the sources of ``module_closure(roots)`` and the versions of jax, jaxlib and
    numpy (module docstring)."""
    h = hashlib.sha256()
    for name, source in sorted(module_closure(roots).items()):
        h.update(f"{name}\n{hashlib.sha256(source.encode()).hexdigest()}\n".encode())
    for pkg in _VERSIONED:
        try:
            h.update(f"{pkg}=={importlib.metadata.version(pkg)}\n".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{pkg} missing\n".encode())
    return h.hexdigest()


# ----------------------------------------------------------------------------- lock


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` for the block (module docstring).

    Raises:
        CheckpointError: if another process holds it.
    """
    path = folder / ".lock"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as err:
        raise CheckpointError(f"{path}: cannot open the checkpoint lock ({err.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise CheckpointError(
                f"{folder} is in use by another Monte Carlo run (PID "
                f"{owner}); wait for it or use another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock
