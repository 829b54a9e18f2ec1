"""Configs are parsed strictly: no coercion, plain result names, validated [params] even when
[quick] overrides them, and unknown [expected] quantities reported."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from startrack_jax.cli import main, run_experiment
from startrack_jax.config import ConfigError, load_config, parse_params
from startrack_jax.errors import UsageError
from startrack_jax.results import RunResult, place_outputs
from startrack_jax.runners import RUNNERS

HEAD = '[experiment]\nname = "x"\nkind = "fake"\nreproduces = "r"\n'


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "x.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, match",
    [
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = 0.1, '
            'rel = "false" }\n',
            "rel must be true",
        ),
        (
            HEAD
            + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = 0.1, log = 1 }\n',
            "log must be true",
        ),
        (
            HEAD + '[expected]\nq = { value = "1.0", status = "agree", why = "w", tol = 0.1 }\n',
            "value must be a finite",
        ),
        (
            HEAD + '[expected]\nq = { value = [1.0], status = "agree", why = "w", tol = 0.1 }\n',
            "value must be a finite",
        ),
        (
            HEAD + '[expected]\nq = { value = nan, status = "agree", why = "w", tol = 0.1 }\n',
            "value must be a finite",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = -0.1 }\n',
            "tol must be >= 0",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = true }\n',
            "tol must be a finite",
        ),
        (
            HEAD
            + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = 0.1, note = 3 }\n',
            "note must be a string",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = 0.1, '
            "rel = true, log = true }\n",
            "exclude",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", sigma = "s", tol = 0.1, '
            'why = "w" }\n',
            "tol and sigma exclude",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", tol = 0.1, why = "w", '
            "thesis_sigma = 0.1 }\n",
            "thesis_sigma belongs to sigma",
        ),
        (
            HEAD + '[expected]\nq = { value = 1.0, status = "agree", sigma = "s", '
            "thesis_sigma = -1.0 }\n",
            "thesis_sigma must be a number >= 0",
        ),
        (HEAD + "seed = 1.9\n", "seed must be an integer"),
        (HEAD + "seed = true\n", "seed must be an integer"),
        (HEAD + "seed = -1\n", "seed must be an integer"),
        (HEAD + 'seed = "1"\n', "seed must be an integer"),
        (HEAD + "description = [1]\n", "description must be a string"),
        (HEAD + "params = 3\n", "unknown \\[experiment\\] keys"),
        ("params = 3\n" + HEAD, "\\[params\\] must be a table"),
    ],
)
def test_no_coercion(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_config(_write(tmp_path, text))


@pytest.mark.parametrize(
    "name", ["../x", "/tmp/x", "a/b", "..", ".", ".hidden", "", "a\\b", "x" * 200, "a b", "c:x"]
)
def test_name_must_be_a_plain_file_name(tmp_path, name):
    text = HEAD.replace('name = "x"', f"name = {json.dumps(name)}")
    with pytest.raises(ConfigError, match="plain file name"):
        load_config(_write(tmp_path, text))


def test_missing_config_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_bytes(b'[experiment]\nname = "\xff"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(p)


@dataclass(frozen=True)
class _P:
    n: int = 1
    x: float = 1.0
    flag: bool = False
    pair: tuple[float, float] = (0.0, 1.0)
    names: tuple[str, ...] = ()
    weights: dict[str, float] = field(default_factory=dict)
    checkpoint_dir: str = ""

    def __post_init__(self) -> None:
        if self.n < 0:
            raise ValueError("n must be >= 0")


@pytest.mark.parametrize(
    "params, match",
    [
        (dict(n=[1]), "must be int"),
        (dict(n=1.0), "must be int"),
        (dict(n=True), "must be int"),
        (dict(x=[1.0]), "must be a number"),
        (dict(x=float("nan")), "finite"),
        (dict(x=2**53 + 1), "no exact float"),
        (dict(x=float("inf")), "finite"),
        (dict(flag="false"), "must be bool"),
        (dict(flag=0), "must be bool"),
        (dict(pair=1.0), "must be a list"),
        (dict(pair=[1.0]), "2 entries"),
        (dict(names="abc"), "must be a list"),
        (dict(weights=[1]), "must be a table"),
        (dict(weights={"a": "b"}), "must be a number"),
        (dict(n=-1), "n must be >= 0"),
    ],
)
def test_parse_params_refuses(params, match):
    with pytest.raises(ConfigError, match=match):
        parse_params(_P, params, "cfg")


_SCALARS = st.one_of(
    st.integers(),
    st.floats(),
    st.booleans(),
    st.text(max_size=3),
    st.lists(st.integers(), max_size=2),
)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["n", "x", "flag", "names"]), _SCALARS))
def test_parse_params_property(params):
    """parse_params either returns exactly the given values, typed as declared, or raises
    ConfigError: it never converts (bool→int, float→int, str→bool)."""
    try:
        p = parse_params(_P, params, "cfg")
    except ConfigError:
        return
    for key, value in params.items():
        got = getattr(p, key)
        assert got == (tuple(value) if isinstance(value, list) else value)
        assert type(got) is {"n": int, "x": float, "flag": bool, "names": tuple}[key]


# ---------------------------------------------------------------------------------------------
# run_experiment with a fake runner (fast)


def _fake_runner(p: _P, seed: int) -> RunResult:
    _fake_runner.calls.append(p)
    return RunResult({"q": 1.0, "quantity two": 2.0})


_fake_runner.calls = []


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setitem(RUNNERS, "fake", (_P, _fake_runner))
    _fake_runner.calls.clear()
    return _fake_runner.calls


def test_quick_overridden_params_are_still_checked(tmp_path, fake):
    p = _write(tmp_path, HEAD + '[params]\nn = "bad"\n[quick]\nn = 1\n')
    with pytest.raises(ConfigError, match="\\[params\\]: parameter 'n' must be int"):
        run_experiment(p, quick=True, out=tmp_path / "out")
    assert not fake  # nothing computed


def test_unknown_expected_quantity_is_reported(tmp_path, fake, capsys):
    p = _write(
        tmp_path,
        HEAD
        + '[expected]\n"quantity tow" = { value = 2.0, status = "agree", why = "w", tol = 0.1 }\n',
    )
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "'quantity tow' is not a quantity" in err and "did you mean 'quantity two'" in err
    payload = json.loads((tmp_path / "out" / "x" / "result.json").read_text())
    assert "unknown quantity" in payload["comparison"][0]["note"]  # the work is still saved


def test_known_expected_quantity_exits_0(tmp_path, fake, capsys):
    p = _write(
        tmp_path, HEAD + '[expected]\nq = { value = 1.0, status = "agree", why = "w", tol = 0.1 }\n'
    )
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 0


def test_checkpoint_dir_goes_under_out(tmp_path, fake):
    p = _write(tmp_path, HEAD + '[params]\ncheckpoint_dir = "mc/x"\n')
    run_experiment(p, out=tmp_path / "out")
    assert fake[-1].checkpoint_dir == str(tmp_path / "out" / "mc" / "x")


@pytest.mark.parametrize("bad", ["/tmp/elsewhere", "../elsewhere", "a/../../b"])
def test_checkpoint_dir_outside_out_is_refused(tmp_path, fake, bad):
    p = _write(tmp_path, HEAD + f'[params]\ncheckpoint_dir = "{bad}"\n')
    with pytest.raises(UsageError, match="checkpoint_dir"):
        run_experiment(p, out=tmp_path / "out")
    assert not fake


def test_checkpoint_dir_symlink_out_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "link").symlink_to(tmp_path)
    with pytest.raises(UsageError, match="leaves the output folder"):
        place_outputs(_P(checkpoint_dir="link/x"), out, "cfg")


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(st.sampled_from(["a", "b", "..", ".", "/", "c", "//"]), min_size=1, max_size=6).map(
        "".join
    )
)
def test_place_outputs_never_escapes(tmp_path, rel):
    out = tmp_path / "out"
    try:
        placed = place_outputs(_P(checkpoint_dir=rel), out, "cfg")
    except UsageError:
        return
    assert Path(placed.checkpoint_dir).resolve().is_relative_to(out.resolve())


_EXPERIMENTS = sorted((Path(__file__).parents[2] / "experiments").glob("*.toml"))


@pytest.mark.parametrize("path", _EXPERIMENTS, ids=lambda p: p.stem)
def test_every_shipped_config_passes_the_strict_parser(path, tmp_path):
    """The strict checks accept every shipped config, with and without --quick, and put its
    checkpoints under --out."""
    config = load_config(path)
    cls, _ = RUNNERS[config.kind]
    for quick in (False, True):
        params = parse_params(cls, config.resolved_params(quick), str(path))
        placed = place_outputs(params, tmp_path, str(path))
        if getattr(placed, "checkpoint_dir", ""):
            assert Path(placed.checkpoint_dir).is_relative_to(tmp_path)


def test_monte_carlo_acceptance_threshold_is_checked():
    from startrack_jax.runners.montecarlo import PyramidMonteCarlo

    with pytest.raises(ConfigError, match="max_false_match must be in"):
        parse_params(PyramidMonteCarlo, dict(max_false_match=2.0), "cfg")
    p = parse_params(PyramidMonteCarlo, dict(max_false_match=1e-3, mirror_test=True), "cfg")
    assert p.pyramid().max_false_match == 1e-3 and p.pyramid().mirror_test
    assert PyramidMonteCarlo().pyramid().max_false_match is None
    # PyramidConfig's own checks are parse errors too (a message, not a traceback mid-run)
    with pytest.raises(ConfigError, match="withhold_confusable reads neighbours within"):
        parse_params(
            PyramidMonteCarlo, dict(tolerance_arcsec=700.0, withhold_confusable=True), "cfg"
        )
