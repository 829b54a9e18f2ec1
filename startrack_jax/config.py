"""Experiment configs: TOML files under ``experiments/`` parsed into frozen dataclasses.

A config has four tables::

    [experiment]  name, kind (the runner), reproduces (thesis table/figure), seed, description
    [params]      the runner's parameters (checked against its parameter dataclass)
    [quick]       overrides applied with ``--quick`` (small, fast settings for CI)
    [expected]    thesis values: quantity = { value = ..., status = "agree" | "differs: why",
                  tolerance ..., note = "" } (format and comparison: ``startrack_jax.expected``)

``expected`` is read only by the comparison printed beside the results; runners never see it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from .errors import UsageError
from .expected import STATUSES, Expected
from .files import plain_name

T = TypeVar("T")


@dataclass(frozen=True)
class ExperimentConfig:
    """A parsed experiment file. ``params`` and ``quick`` are read-only mappings."""

    name: str
    kind: str
    reproduces: str
    description: str
    seed: int
    params: Mapping[str, Any]
    quick: Mapping[str, Any]
    expected: tuple[Expected, ...]
    path: str

    def resolved_params(self, quick: bool = False) -> dict[str, Any]:
        """``params`` with the ``[quick]`` overrides applied when ``quick``."""
        out = dict(self.params)
        if quick:
            out.update(self.quick)
        return out


class ConfigError(UsageError):
    """A config file that is missing, malformed, or holds a value of the wrong type or range."""


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _finite(x: Any, where: str) -> float:
    _check(_is_number(x) and math.isfinite(x), f"{where} must be a finite number, got {x!r}")
    return float(x)


def _table(data: dict, key: str, path: Path) -> dict:
    value = data.get(key, {})
    _check(isinstance(value, dict), f"{path}: [{key}] must be a table, got {value!r}")
    return value


def _expected(path: Path, quantity: str, entry: Any) -> Expected:
    """Parse one ``[expected]`` entry (format: ``startrack_jax.expected``)."""
    where = f"{path}: [expected] {quantity!r}"
    _check(
        isinstance(entry, dict) and "value" in entry and "status" in entry,
        f'{where} needs {{ value = ..., status = "agree" | "differs: <reason>" }}',
    )
    bad = set(entry) - {
        "value",
        "status",
        "tol",
        "rel",
        "log",
        "why",
        "binomial",
        "thesis_n",
        "note",
        "sigma",
        "thesis_sigma",
    }
    _check(not bad, f"{where} has unknown keys {sorted(bad)}")
    value = _finite(entry["value"], f"{where} value")
    text = entry["status"]
    _check(isinstance(text, str), f"{where} status must be a string, got {text!r}")
    status, _, reason = (part.strip() for part in text.partition(":"))
    _check(
        status in STATUSES,
        f"{where} status must be 'agree', 'differs: <reason>' or "
        f"'not reproduced: <reason>', got {text!r}",
    )
    need = "agree takes no reason" if status == "agree" else f"{status} needs a reason"
    _check((status == "agree") == (not reason), f"{where}: {need} (status = {text!r})")
    strings = {}
    for key in ("why", "binomial", "note", "sigma"):
        strings[key] = entry.get(key, "")
        _check(isinstance(strings[key], str), f"{where} {key} must be a string")
    flags = {}
    for key in ("rel", "log"):
        flags[key] = entry.get(key, False)
        _check(
            isinstance(flags[key], bool), f"{where} {key} must be true or false, got {flags[key]!r}"
        )
    _check(not (flags["rel"] and flags["log"]), f"{where}: rel and log exclude each other")
    tol = entry.get("tol")
    if tol is not None:
        tol = _finite(tol, f"{where} tol")
        _check(tol >= 0, f"{where} tol must be >= 0, got {tol!r}")
        _check(not strings["binomial"], f"{where}: tol and binomial exclude each other")
        _check(bool(strings["why"]), f"{where}: a tol needs its one-line justification, why = ...")
    elif strings["sigma"]:
        _check(not strings["binomial"], f"{where}: sigma and binomial exclude each other")
        _check(not (flags["rel"] or strings["why"]), f"{where}: rel and why belong to a tol")
    else:
        _check(
            not (flags["rel"] or flags["log"] or strings["why"]),
            f"{where}: rel, log and why belong to a tol",
        )
    _check(not (tol is not None and strings["sigma"]), f"{where}: tol and sigma exclude each other")
    thesis_sigma = _thesis_number(entry, "thesis_sigma", "sigma", strings, where)
    thesis_n = _thesis_number(entry, "thesis_n", "binomial", strings, where)
    _check(
        not strings["binomial"] or 0 <= value <= 1,
        f"{where}: a binomial value is a rate in [0, 1], got {value!r}",
    )
    _check(
        status != "agree" or tol is not None or bool(strings["binomial"] or strings["sigma"]),
        f"{where}: status agree needs a tolerance (tol + why, binomial or sigma)",
    )
    return Expected(
        quantity,
        value,
        status,
        reason,
        tol,
        flags["rel"],
        flags["log"],
        strings["why"],
        strings["binomial"],
        thesis_n,
        strings["note"],
        strings["sigma"],
        thesis_sigma,
    )


def _thesis_number(entry: dict, key: str, owner: str, strings: dict, where: str) -> float:
    """``entry[key]`` (default 0): a number >= 0, allowed only beside ``owner``."""
    value = entry.get(key, 0)
    _check(
        _is_number(value) and math.isfinite(value) and value >= 0,
        f"{where} {key} must be a number >= 0, got {value!r}",
    )
    _check(bool(strings[owner]) or key not in entry, f"{where}: {key} belongs to {owner}")
    return float(value)


def load_config(path: str | Path) -> ExperimentConfig:
    """Parse and validate an experiment TOML file. Nothing is coerced: every value must have
    its type (``rel = "false"``, ``seed = 1.9`` or a list where a number belongs are errors).

    Raises:
        ConfigError (a ``ValueError``): with the file name on an unreadable file, invalid TOML,
            a missing table or key, an unknown key, a ``[quick]`` key absent from ``[params]``,
            a ``name`` that is not a plain file name, a seed that is not an integer in
            [0, 2⁶³), or a malformed ``[expected]`` entry.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"{path}: cannot read config: {err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: invalid TOML: {err}") from None
    unknown = set(data) - {"experiment", "params", "quick", "expected"}
    _check(not unknown, f"{path}: unknown tables {sorted(unknown)}")
    exp = data.get("experiment")
    _check(isinstance(exp, dict), f"{path}: missing [experiment] table")
    for key in ("name", "kind", "reproduces"):
        _check(isinstance(exp.get(key), str), f"{path}: [experiment] needs a string '{key}'")
    extra = set(exp) - {"name", "kind", "reproduces", "description", "seed"}
    _check(not extra, f"{path}: unknown [experiment] keys {sorted(extra)}")
    try:
        plain_name(exp["name"], "[experiment] name")
    except UsageError as err:
        raise ConfigError(f"{path}: {err}") from None
    description = exp.get("description", "")
    _check(isinstance(description, str), f"{path}: [experiment] description must be a string")
    seed = exp.get("seed", 0)
    _check(
        isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2**63,
        f"{path}: [experiment] seed must be an integer in [0, 2^63), got {seed!r}",
    )
    params, quick = _table(data, "params", path), _table(data, "quick", path)
    stray = set(quick) - set(params)
    _check(not stray, f"{path}: [quick] overrides keys not in [params]: {sorted(stray)}")
    expected = [_expected(path, q, e) for q, e in _table(data, "expected", path).items()]
    return ExperimentConfig(
        name=exp["name"],
        kind=exp["kind"],
        reproduces=exp["reproduces"],
        description=description,
        seed=seed,
        params=types.MappingProxyType(params),
        quick=types.MappingProxyType(quick),
        expected=tuple(expected),
        path=str(path),
    )


def parse_params(cls: type[T], params: Mapping[str, Any], where: str = "") -> T:
    """Build the frozen parameter dataclass ``cls`` from a mapping, strictly.

    Unknown keys, missing required keys, values of the wrong type and non-finite numbers raise
    ``ConfigError``; so does a ``ValueError`` of the dataclass' own checks (``__post_init__``).
    Lists become tuples (so the dataclass stays hashable); ints are accepted for floats, nothing
    else is converted (no bool for int, no float for int, no scalar for a list).
    """
    if not isinstance(params, Mapping):
        raise ConfigError(f"{where} must be a table, got {params!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(params) - set(fields)
    if unknown:
        raise ConfigError(f"{where}: unknown parameters {sorted(unknown)}; known {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, value in params.items():
        values[name] = _coerce(value, hints[name], f"{where}: parameter {name!r}")
    missing = [
        n
        for n, f in fields.items()
        if n not in values
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{where}: missing parameters {missing}")
    try:
        return cls(**values)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(f"{where}: {err}") from None


def _coerce(value: Any, hint: Any, where: str) -> Any:
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, got {value!r}")
        return parse_params(hint, value, where)
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        for arm in typing.get_args(hint):
            if arm is type(None) and value is None:
                return None
            try:
                return _coerce(value, arm, where)
            except ConfigError:
                continue
        raise ConfigError(f"{where} must be {hint}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        args = typing.get_args(hint)
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        if inner is None:
            if len(args) != len(value):
                raise ConfigError(f"{where} must have {len(args)} entries, got {value!r}")
            return tuple(_coerce(v, a, where) for v, a in zip(value, args, strict=True))
        return tuple(_coerce(v, inner, where) for v in value)
    if origin is dict:
        key_hint, value_hint = typing.get_args(hint)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, got {value!r}")
        return {
            _coerce(k, key_hint, where): _coerce(v, value_hint, f"{where}[{k!r}]")
            for k, v in value.items()
        }
    if hint is float:
        if not _is_number(value) or not math.isfinite(value):
            raise ConfigError(f"{where} must be a number (finite), got {value!r}")
        if isinstance(value, int) and float(value) != value:
            raise ConfigError(f"{where}: the integer {value} has no exact float value")
        return float(value)
    if hint in (int, str, bool):
        if not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
            raise ConfigError(f"{where} must be {hint.__name__}, got {value!r}")
        return value
    return value
