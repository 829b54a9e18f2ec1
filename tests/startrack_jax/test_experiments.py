"""Every experiment config runs in --quick mode and every ``agree`` thesis value agrees within
the tolerance quick mode's N allows (a perturbed thesis value is flagged); config parsing
refuses bad files."""

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from startrack_jax.cli import main, run_experiment
from startrack_jax.config import load_config, parse_params
from startrack_jax.results import RunResult, comparison_rows

EXPERIMENTS = sorted((Path(__file__).parents[2] / "experiments").glob("*.toml"))


def test_there_are_experiments():
    assert len(EXPERIMENTS) >= 7


@pytest.mark.spread
@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_experiment_runs_quick(path, tmp_path, capsys):
    out = run_experiment(path, quick=True, out=tmp_path)
    payload = json.loads(Path(out["json"]).read_text())
    config = load_config(path)
    assert payload["provenance"]["experiment"] == config.name
    assert payload["provenance"]["versions"]["jax"]
    # every thesis value in [expected] got a number from the run, but those we state we do
    # not compute ("not reproduced: <what is missing>", expected.py)
    computed = {r["quantity"] for r in payload["comparison"] if r["ours"] is not None}
    assert {e.quantity for e in config.expected if e.status != "not reproduced"} <= computed
    assert list((tmp_path / config.name).glob("*.png"))
    header = next(line for line in capsys.readouterr().out.splitlines() if "|" in line)
    assert [c.strip() for c in header.split("|")][:3] == ["quantity", "thesis", "ours"]
    rows = {r["quantity"]: r for r in out["rows"]}
    failing = [
        (q, r["thesis"], r["ours"], r["tolerance"])
        for q, r in rows.items()
        if r["status"] == "fails"
    ]
    assert not failing  # every `agree` value within its (quick-mode, statistical) tolerance
    # the comparison is not vacuous: each agree entry, its thesis value moved well outside the
    # tolerance, is flagged (the run is reused, not repeated)
    result = RunResult(payload["quantities"])
    for e in config.expected:
        if e.status != "agree" or rows[e.quantity]["status"] == "undecided":
            continue
        moved = dataclasses.replace(
            config, expected=(_perturbed(e, rows[e.quantity], payload["quantities"]),)
        )
        assert comparison_rows(moved, result)[0]["status"] == "fails", e.quantity


def _perturbed(e, row, quantities):
    """``e`` with its thesis value 10 tolerances away from ours."""
    ours = row["ours"]
    if e.sigma:
        width = math.hypot(quantities[e.sigma], e.thesis_sigma)
        return dataclasses.replace(
            e, value=ours * 10 ** (10 * width) if e.log else ours + 10 * width
        )
    if e.binomial:
        n = row["n"]
        step = 10 * math.sqrt(max(ours * (1 - ours), 1 / n) / n)
        return dataclasses.replace(e, value=ours + step if ours + step <= 1 else ours - step)
    if e.log:
        return dataclasses.replace(e, value=ours * 10 ** (10 * e.tol + 1))
    width = e.tol * abs(e.value) if e.rel else e.tol
    return dataclasses.replace(e, value=ours + 10 * width + 1e-9 + (abs(ours) if e.rel else 0))


def _write(tmp_path, text):
    p = tmp_path / "x.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, match",
    [
        ("[params]\na = 1\n", "missing \\[experiment\\]"),
        ('[experiment]\nname = "x"\nkind = "k"\n', "reproduces"),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[quick]\nn = 1\n',
            "not in \\[params\\]",
        ),
        ('[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\nq = 1\n', "value = "),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\n'
            'q = { value = 1, status = "agree" }\n',
            "needs a tolerance",
        ),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\n'
            'q = { value = 1, status = "agree", tol = 0.1 }\n',
            "justification",
        ),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\n'
            'q = { value = 1, status = "differs" }\n',
            "needs a reason",
        ),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\n'
            'q = { value = 1, status = "close enough" }\n',
            "status must be",
        ),
        (
            '[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[expected]\n'
            'q = { value = 2, status = "agree", binomial = "n" }\n',
            "rate in \\[0, 1\\]",
        ),
        ('[experiment]\nname="x"\nkind="k"\nreproduces="r"\n[extra]\n', "unknown tables"),
        ("[experiment\n", "invalid TOML"),
    ],
)
def test_bad_configs_raise(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        load_config(_write(tmp_path, text))


def test_unknown_kind_is_a_clear_cli_error(tmp_path, capsys):
    p = _write(tmp_path, '[experiment]\nname="x"\nkind="nope"\nreproduces="r"\n')
    assert main(["run", str(p), "--out", str(tmp_path)]) == 2
    assert "unknown kind" in capsys.readouterr().err


@dataclass(frozen=True)
class _Params:
    n: int
    x: float = 1.0
    names: tuple[str, ...] = ()


def test_parse_params_is_strict():
    assert parse_params(_Params, {"n": 3, "x": 2, "names": ["a"]}) == _Params(3, 2.0, ("a",))
    with pytest.raises(ValueError, match="unknown parameters"):
        parse_params(_Params, {"n": 3, "y": 1})
    with pytest.raises(ValueError, match="missing"):
        parse_params(_Params, {})
    with pytest.raises(ValueError, match="must be int"):
        parse_params(_Params, {"n": 2.5})
    with pytest.raises(ValueError, match="must be a number"):
        parse_params(_Params, {"n": 1, "x": "fast"})
