"""A user's mistake at the CLI gives one line ``startrack: error: ...`` and exit status 2, before
any computation; a bug keeps its traceback."""

from __future__ import annotations

import pytest

from startrack_jax.cli import main
from startrack_jax.results import RunResult
from startrack_jax.runners import RUNNERS

from .test_catalog_readers import VEGA_HIP, _hip, _write
from .test_config_validation import _P, HEAD


def _user_error(capsys, argv, match):
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("startrack: error: "), captured.err
    assert match in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out


def test_missing_config(tmp_path, capsys):
    _user_error(
        capsys, ["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)], "cannot read config"
    )


def test_missing_experiments_folder(tmp_path, capsys):
    assert main(["reproduce", "--experiments", str(tmp_path / "none")]) == 2
    assert "no experiment configs" in capsys.readouterr().err


@pytest.fixture
def calls(monkeypatch):
    done = []

    def runner(p, seed):
        done.append(p)
        return RunResult({"q": 1.0})

    monkeypatch.setitem(RUNNERS, "fake", (_P, runner))
    return done


def test_unwritable_out_fails_before_computing(tmp_path, capsys, calls):
    cfg = _write(tmp_path / "x.toml", [HEAD])
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    _user_error(capsys, ["run", str(cfg), "--out", str(blocker / "sub")], "cannot write to --out")
    assert not calls


def test_bad_name_never_writes_outside_out(tmp_path, capsys, calls):
    cfg = _write(tmp_path / "x.toml", [HEAD.replace('name = "x"', 'name = "../escape"')])
    _user_error(capsys, ["run", str(cfg), "--out", str(tmp_path / "out")], "plain file name")
    assert not (tmp_path / "escape").exists() and not calls


def test_a_bug_keeps_its_traceback(tmp_path, monkeypatch):
    def runner(p, seed):
        raise ValueError("internal shape mismatch")  # a ValueError that is not a UsageError

    monkeypatch.setitem(RUNNERS, "fake", (_P, runner))
    cfg = _write(tmp_path / "x.toml", [HEAD])
    with pytest.raises(ValueError, match="internal shape mismatch"):
        main(["run", str(cfg), "--out", str(tmp_path / "out")])


_BOUND = ["bound", "--diameter", "0.05", "--exposure", "0.2"]


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--colour", "B-Q"], "unknown band 'Q'"),
        (["--colour", "BV"], "--colour must look like"),
        (["--magnitude", "Z"], "unknown band 'Z'"),
        (["--dec", "100"], "--dec must be a number in [-90, 90]"),
        (["--ra", "-5"], "--ra"),
        (["--fov", "-5"], "--fov must be a number in (0, 180]"),
        (["--fov", "nan"], "--fov"),
        (["--roll", "inf"], "--roll"),
        (["--t-min", "0"], "--t-min"),
        (["--t-min", "9000", "--t-max", "5000"], "must be below --t-max"),
        (["--catalog", "hip3"], "unknown catalogue"),
        (["--catalog", "hip_main"], "give the path"),
        (["--catalog", "hip_main", "--path", "/no/such/file"], "no such file"),
        (["--catalog", "2mass", "--path", "/no/such/psc_*.gz"], "no 2MASS files"),
    ],
)
def test_bound_argument_errors(capsys, extra, match):
    _user_error(capsys, _BOUND + extra, match)


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_bound_design_must_be_positive_finite(capsys, value):
    _user_error(capsys, ["bound", "--diameter", value, "--exposure", "0.2"], "--diameter")
    _user_error(capsys, ["bound", "--diameter", "0.05", "--exposure", value], "--exposure")


def test_bound_catalogue_value_error_is_one_line(tmp_path, capsys):
    path = _write(tmp_path / "hip_main.dat", [VEGA_HIP, _hip(7, H8="279.2", H9="1000.0", H5="3.0")])
    _user_error(
        capsys, _BOUND + ["--catalog", "hip_main", "--path", str(path)], f"{path}:2: field dec"
    )


def test_bound_without_usable_stars_is_an_error(tmp_path, capsys):
    path = _write(tmp_path / "hip_main.dat", [_hip(7, H8="279.2", H9="38.7")])  # no V, B-V
    _user_error(
        capsys, _BOUND + ["--catalog", "hip_main", "--path", str(path)], "none of its 1 stars"
    )


def test_bound_with_too_few_stars_in_fov_is_an_error(tmp_path, capsys):
    path = _write(tmp_path / "hip_main.dat", [VEGA_HIP])
    _user_error(
        capsys,
        _BOUND + ["--catalog", "hip_main", "--path", str(path), "--fov", "10"],
        "too few stars",
    )


def test_bound_missing_colour_in_catalogue(tmp_path, capsys):
    path = _write(tmp_path / "hip_main.dat", [VEGA_HIP])
    _user_error(
        capsys,
        _BOUND + ["--catalog", "hip_main", "--path", str(path), "--colour", "J-H"],
        "has no J-H colour",
    )
