"""The reproduction report and the CLI around it: counting-statistics comparisons, zero-event
upper limits, ``reproduce``'s progress, summary and exit status, ``report`` from saved results,
the committed ``docs/REPRODUCTION.md`` and README table kept current, ``--version``, ``list``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from startrack_jax import report
from startrack_jax.cli import main
from startrack_jax.expected import Expected, binomial_z, zero_event_upper_limit
from startrack_jax.results import RunResult
from startrack_jax.runners import RUNNERS

from .test_config_validation import _P

ROOT = Path(__file__).parents[2]
EXPERIMENTS = sorted((ROOT / "experiments").glob("*.toml"))


def test_zero_event_upper_limit_is_the_exact_binomial_limit():
    n = 10_000
    p = zero_event_upper_limit(n)
    assert (1 - p) ** n == pytest.approx(0.05)
    assert p == pytest.approx(3 / n, rel=0.01)  # the Poisson "rule of three"


def test_binomial_z():
    # one-sample (thesis exact): 1 % against 0.99 in 1e4 trials is 10 sigma... of 1e-3
    assert binomial_z(0.98, 10_000, 0.99, 0) == pytest.approx(-0.01 / math.sqrt(0.99e-4 * 0.01))
    # pooled two-proportion test, symmetric in the two samples
    z = binomial_z(0.003, 1e4, 0.0035, 5e6)
    assert z == pytest.approx(-binomial_z(0.0035, 5e6, 0.003, 1e4))
    assert binomial_z(0.0, 1e4, 0.0, 5e6) == 0.0
    assert binomial_z(0.1, 1e4, 0.0, 0) == math.inf


def test_zero_events_against_a_small_thesis_rate_agree_at_quick_n():
    e = Expected("rate", 2.5e-5, "agree", binomial="n", thesis_n=5e6)
    c = e.compare({"rate": 0.0, "n": 1e4})
    assert c.within and c.upper_limit == pytest.approx(3e-4, rel=0.01)
    # the same 0 events in 1e6 scenes against 2.5e-5 (125 thesis events) is ~5 sigma low
    assert not e.compare({"rate": 0.0, "n": 1e6}).within


@pytest.fixture
def fake(monkeypatch):
    """A runner "fake" returning a rate of 3 events in 1000 trials and a value of 1.0."""
    monkeypatch.setitem(
        RUNNERS,
        "fake",
        (_P, lambda p, seed: RunResult({"rate": 0.003, "trials": 1000.0, "q": 1.0})),
    )


def _config(folder: Path, name: str, expected: str) -> Path:
    folder.mkdir(exist_ok=True)
    p = folder / f"{name}.toml"
    p.write_text(
        f'[experiment]\nname = "{name}"\nkind = "fake"\nreproduces = "Table {name}"\n'
        f"[expected]\n{expected}"
    )
    return p


AGREE = 'rate = { value = 0.004, status = "agree", binomial = "trials", thesis_n = 5000000 }\n'
DIFFERS = 'q = { value = 2.0, status = "differs: a stated model difference" }\n'


def test_reproduce_progress_summary_report_and_exit(tmp_path, fake, capsys):
    exp = tmp_path / "exp"
    _config(exp, "a", AGREE)
    _config(exp, "b", DIFFERS)
    _config(exp, "c", "")
    out = tmp_path / "out"
    assert main(["reproduce", "--experiments", str(exp), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "[1/3] a" in text and "[3/3] c" in text
    assert (
        "3 experiments: 1 agree, 1 differ (stated reasons), 0 not reproduced, 0 fail; "
        "1 without thesis values" in text
    )
    md = (out / "REPRODUCTION.md").read_text()
    assert "| Table a: rate | 0.004 | 0.003 | agrees (z = " in md
    assert "differs: a stated model difference" in md
    payload = json.loads((out / "reproduction.json").read_text())
    assert payload["summary"] == {"agrees": 1, "differs": 1}


def test_a_perturbed_thesis_value_fails_and_exits_1(tmp_path, fake, capsys):
    exp = tmp_path / "exp"
    _config(exp, "a", AGREE.replace("0.004", "0.03"))  # 10x: far outside counting statistics
    out = tmp_path / "out"
    assert main(["reproduce", "--experiments", str(exp), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "1 fail" in text and "FAILS: a: rate" in text
    assert "**FAILS**" in (out / "REPRODUCTION.md").read_text()
    # `run` and `report` give the same verdict
    assert main(["run", str(exp / "a.toml"), "--out", str(out)]) == 1
    assert main(["report", "--results", str(out), "--experiments", str(exp)]) == 1


def test_report_redoes_the_comparison_from_saved_results(tmp_path, fake, capsys):
    exp = tmp_path / "exp"
    cfg = _config(exp, "a", AGREE.replace("0.004", "0.03"))
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out)]) == 1
    cfg.write_text(cfg.read_text().replace('"agree"', '"differs: model"'))  # config edited
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{report.README_BEGIN}\nold\n{report.README_END}\noutro\n")
    assert (
        main(["report", "--results", str(out), "--experiments", str(exp), "--readme", str(readme)])
        == 0
    )
    assert "1 differ" in (out / "REPRODUCTION.md").read_text()
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("outro\n") and "old" not in text
    assert "| Table a | `" in text and "| 1 differ |" in text


def test_report_without_saved_results_is_a_usage_error(tmp_path, fake, capsys):
    exp = tmp_path / "exp"
    _config(exp, "a", AGREE)
    assert main(["report", "--results", str(tmp_path / "none"), "--experiments", str(exp)]) == 2
    assert "no such results folder or reproduction.json" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["report", "--results", str(tmp_path / "empty"), "--experiments", str(exp)]) == 2
    assert "no current saved result for" in capsys.readouterr().err
    bad = tmp_path / "bad"
    (bad / "a").mkdir(parents=True)
    for text, match in [
        ("{", "not valid JSON"),
        ('{"quantities": {"rate": "x"}, "provenance": {}}', "not a saved result"),
    ]:
        (bad / "a" / "result.json").write_text(text)
        assert main(["report", "--results", str(bad), "--experiments", str(exp)]) == 2
        assert match in capsys.readouterr().err
    (bad / "reproduction.json").write_text('{"experiments": [{"name": "a", "saved": 1}]}')
    argv = ["report", "--results", str(bad / "reproduction.json"), "--experiments", str(exp)]
    assert main(argv) == 2 and "not a saved result" in capsys.readouterr().err


def test_report_combines_full_runs_with_a_saved_report(tmp_path, fake, capsys):
    """Per experiment the first full result among the sources, else the first quick one; a
    reproduction.json is a source (its records keep quantities and provenance); a saved result
    whose [params] changed is stale and refused."""
    exp = tmp_path / "exp"
    cfg_a = _config(exp, "a", AGREE)
    _config(exp, "b", DIFFERS)
    for cfg in (cfg_a, exp / "b.toml"):
        cfg.write_text(cfg.read_text() + "[params]\nn = 1\n[quick]\nn = 2\n")
    quick, full = tmp_path / "quick", tmp_path / "full"
    assert main(["reproduce", "--quick", "--experiments", str(exp), "--out", str(quick)]) == 0
    assert main(["run", str(cfg_a), "--out", str(full)]) == 0
    capsys.readouterr()
    sources = ["--results", str(full), "--results", str(quick / "reproduction.json")]
    write = tmp_path / "docs" / "REPRODUCTION.md"
    argv = ["report", *sources, "--experiments", str(exp), "--write", str(write)]
    assert main(argv) == 0
    md = write.read_text()
    assert "1 experiments run at their full settings and 1 at their `--quick` settings" in md
    assert "b.toml` (*quick*) |" in md and "a.toml` |" in md
    records = json.loads((write.parent / "reproduction.json").read_text())["experiments"]
    assert [r["quick"] for r in records] == [False, True]
    # the written report is itself a source: the same report again from it alone
    again = tmp_path / "again" / "REPRODUCTION.md"
    argv = ["report", "--results", str(write.parent / "reproduction.json"), "--write", str(again)]
    assert main([*argv, "--experiments", str(exp)]) == 0
    assert again.read_text() == md
    # where a run writes is not what it computes: a new checkpoint_dir keeps the result current
    cfg_a.write_text(cfg_a.read_text().replace("n = 1\n", 'n = 1\ncheckpoint_dir = "mc/a"\n', 1))
    assert main(["report", *sources, "--experiments", str(exp), "--write", str(write)]) == 0
    assert "stale" not in capsys.readouterr().err and "a.toml` |" in write.read_text()
    # a changed full [params]: the full result is stale; the quick one still fits its [quick]
    cfg_a.write_text(cfg_a.read_text().replace("n = 1", "n = 3"))
    assert main(["report", *sources, "--experiments", str(exp), "--write", str(write)]) == 0
    assert "a's saved result is stale" in capsys.readouterr().err
    assert "a.toml` (*quick*)" in write.read_text()
    cfg_a.write_text(cfg_a.read_text().replace("n = 2", "n = 4"))  # and the quick one too
    assert main(["report", *sources, "--experiments", str(exp), "--write", str(write)]) == 2
    assert "no current saved result for" in capsys.readouterr().err


def test_committed_report_is_current():
    """docs/REPRODUCTION.md must be regenerated when a config changes (its header's command)."""
    md = (ROOT / "docs" / "REPRODUCTION.md").read_text()
    stored = re.search(r"config_hash: `([0-9a-f]+)`", md).group(1)
    assert stored == report.config_hash(EXPERIMENTS), (
        "experiments/*.toml changed: regenerate docs/REPRODUCTION.md with the command in its header"
    )
    records = json.loads((ROOT / "docs" / "reproduction.json").read_text())["experiments"]
    assert sorted(Path(r["config"]).name for r in records) == [p.name for p in EXPERIMENTS]
    assert not [r for rec in records for r in rec["rows"] if r["status"] == "fails"]


def test_committed_report_follows_from_its_saved_quantities(tmp_path, monkeypatch):
    """The committed report is exactly what `startrack report` makes of the quantities saved in
    docs/reproduction.json and the current configs: no row was edited by hand, every saved
    result is current (its config's [params] and seed), and none is lost with a results folder."""
    monkeypatch.chdir(ROOT)  # configs are named by their path relative to the repository
    write = tmp_path / "REPRODUCTION.md"
    argv = ["report", "--results", "docs/reproduction.json", "--write", str(write)]
    assert main(argv) == 0
    assert write.read_text() == (ROOT / "docs" / "REPRODUCTION.md").read_text()


def test_readme_table_matches_the_report():
    records = json.loads((ROOT / "docs" / "reproduction.json").read_text())["experiments"]
    assert report.readme_table(records) in (ROOT / "README.md").read_text()


def test_version_list_and_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.startswith("startrack ")
    assert main(["list", "--experiments", str(ROOT / "experiments")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(EXPERIMENTS)
    assert any(line.startswith("table_5_3_v01_position ") and "Table 5.3" in line for line in lines)
    for argv in (["--help"], ["run", "--help"], ["reproduce", "--help"], ["report", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        text = capsys.readouterr().out
        assert "``" not in text and ":func:" not in text, argv
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "CONFIG an experiment config file" in text and "startrack list" in text


def test_sigma_tolerance_uses_the_runs_own_sigma():
    """A ``sigma`` entry's width comes from the run: the same ratio agrees at a quick run's σ
    and fails at a full run's; no event yet (σ inf) decides nothing."""
    e = Expected("f", 2.0, "agree", sigma="f, 1-sigma", log=True, thesis_sigma=0.01)
    wide = e.compare({"f": 1.5, "f, 1-sigma": 0.2})
    narrow = e.compare({"f": 1.5, "f, 1-sigma": 0.02})
    assert wide.within is True and narrow.within is False
    assert narrow.z == pytest.approx(math.log10(0.75) / math.hypot(0.02, 0.01))
    assert e.compare({"f": math.inf, "f, 1-sigma": math.inf}).within is None
