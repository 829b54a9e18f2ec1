"""Checkpoint chunks are checksummed and validated, the fingerprint follows the source of every
imported project module, and a lock keeps two runs out of one folder."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from startrack_jax import checkpoints as ck
from startrack_jax import montecarlo as mc
from startrack_jax.files import atomic_write, atomic_writer

N_BINS = len(mc.HIST_EDGES_ARCSEC) - 1
FP = "f" * 64


def _counts(scenes=10):
    c = dict.fromkeys(mc.COUNT_KEYS, 0)
    c.update(
        scenes=scenes,
        scored=scenes,
        status_identified=scenes - 2,
        status_no_match=2,
        success=scenes - 3,
        error_gt_1deg=1,
        error_gt_30deg=1,
        stars_observed=50,
        stars_identified=40,
        stars_correct=39,
        stars_incorrect=1,
    )
    return c


def _hist(c):
    h = np.zeros(N_BINS, np.int64)
    h[20] = c["status_identified"] - c["attitude_nonfinite"]
    return h


def _chunk(tmp_path, c=None, edit=None, resign=True, start=0, stop=10):
    c = _counts() if c is None else c
    payload = ck.chunk_payload(FP, start, stop, c, _hist(c), 1.5)
    if edit is not None:
        edit(payload)
        if resign:  # a consistent checksum, so that the content checks are what is tested
            body = {k: v for k, v in payload.items() if k != "sha256"}
            payload["sha256"] = ck.hashlib.sha256(ck._canonical(body)).hexdigest()
    path = tmp_path / ck.chunk_name(start, stop)
    ck.write_chunk(path, payload)
    return path


def _load(path, start=0, stop=10):
    return ck.load_chunk(path, FP, start, stop, mc.COUNT_KEYS, N_BINS)


def test_good_chunk_round_trips(tmp_path):
    c, h, s = _load(_chunk(tmp_path))
    assert c == _counts() and (h == _hist(_counts())).all() and s == 1.5


def _set(key, value):
    return lambda p: p["counts"].__setitem__(key, value)


@pytest.mark.parametrize(
    "edit, resign, match",
    [
        (_set("success", 8), False, "checksum mismatch"),  # a changed digit
        (_set("success", -1), True, "non-negative integers"),
        (_set("success", 7.0), True, "non-negative integers"),
        (_set("success", True), True, "non-negative integers"),
        (_set("status_no_match", 3), True, "scored != sum of statuses"),
        (_set("scenes", 11), True, "range"),
        (lambda p: p["counts"].pop("success"), True, "count names"),
        (lambda p: p["counts"].__setitem__("extra", 1), True, "count names"),
        (lambda p: p["histogram"].append(0), True, "histogram is not"),
        (lambda p: p["histogram"].__setitem__(3, 1), True, "histogram total"),
        (lambda p: p["histogram"].__setitem__(20, -8), True, "histogram is not"),
        (lambda p: p.__setitem__("seconds", float("nan")), True, "seconds"),
        (lambda p: p.__setitem__("seconds", -1.0), True, "seconds"),
        (lambda p: p.__setitem__("fingerprint", "0" * 64), True, "another run"),
        (lambda p: p.__setitem__("start", 5), True, "scenes 5-10"),
        (lambda p: p.pop("sha256"), False, "no sha256"),
    ],
)
def test_bad_chunks_are_named(tmp_path, edit, resign, match):
    path = _chunk(tmp_path, edit=edit, resign=resign)
    with pytest.raises(ck.CheckpointError, match=f"{path}: corrupt .*{match}"):
        _load(path)


@pytest.mark.parametrize("text", ["", "{half a fi", "[1, 2]", "null", "\xff"])
def test_unreadable_chunks_are_named(tmp_path, text):
    path = tmp_path / ck.chunk_name(0, 10)
    path.write_text(text, errors="surrogateescape")
    with pytest.raises(ck.CheckpointError, match=str(path)):
        _load(path)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.data())
def test_any_single_byte_change_is_caught(tmp_path, data):
    path = _chunk(tmp_path)
    raw = bytearray(path.read_bytes())
    i = data.draw(st.integers(0, len(raw) - 1))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != raw[i]))
    raw[i] = new
    path.write_bytes(bytes(raw))
    try:
        got = _load(path)
    except ck.CheckpointError:
        return
    # only a change that JSON ignores (e.g. whitespace) may pass, with identical content
    assert got[0] == _counts() and (got[1] == _hist(_counts())).all() and got[2] == 1.5


def test_corrupt_manifest_is_named(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ck.CheckpointError, match="manifest"):
        ck.open_folder(tmp_path, FP, {})


# ----------------------------------------------------------------------------- fingerprint


def test_fingerprint_covers_scoring_and_imported_modules():
    names = set(ck.module_closure(("startrack_jax.montecarlo",)))
    # montecarlo itself (score()), the simulator, the identifier, the catalogue readers and
    # the photometry they import, found from the import statements
    for m in (
        "startrack_jax.montecarlo",
        "startrack_jax.observe",
        "startrack_jax.starid.pyramid",
        "startrack_jax.starid.reference",
        "startrack_jax.catalog.hipparcos2",
        "startrack_jax",
        "photometry.synthetic",
    ):
        assert m in names, m
    assert "startrack_jax.cli" not in names  # not imported by the Monte Carlo


def test_fingerprint_changes_with_any_source(tmp_path, monkeypatch):
    pkg = tmp_path / "startrack_jax_fake"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(ck, "PROJECT_PACKAGES", ck.PROJECT_PACKAGES + ("startrack_jax_fake",))
    ck.source_fingerprint.cache_clear()
    before = ck.source_fingerprint(("startrack_jax_fake.a",))
    assert set(ck.module_closure(("startrack_jax_fake.a",))) == {
        "startrack_jax_fake",
        "startrack_jax_fake.a",
        "startrack_jax_fake.b",
    }
    (pkg / "b.py").write_text("X = 2\n")  # an indirectly imported module changes
    ck.source_fingerprint.cache_clear()
    assert ck.source_fingerprint(("startrack_jax_fake.a",)) != before
    ck.source_fingerprint.cache_clear()


# ----------------------------------------------------------------------------- lock


def test_second_process_cannot_share_the_folder(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
            import sys, time
            from pathlib import Path
            from startrack_jax.checkpoints import folder_lock
            with folder_lock(Path({str(tmp_path)!r})):
                print("locked", flush=True)
                sys.stdin.readline()
        """),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(ck.CheckpointError, match=f"in use by another .*PID {holder.pid}"):
            with ck.folder_lock(tmp_path):
                pass
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
        holder.stdout.close()
    with ck.folder_lock(tmp_path):  # released when its holder ended
        pass


def test_lock_released_when_holder_is_killed(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
            import time
            from pathlib import Path
            from startrack_jax.checkpoints import folder_lock
            with folder_lock(Path({str(tmp_path)!r})):
                print("locked", flush=True)
                time.sleep(60)
        """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    holder.kill()
    holder.wait(timeout=30)
    holder.stdout.close()
    with ck.folder_lock(tmp_path):  # no stale lock
        pass


def test_lock_does_not_follow_a_planted_symlink(tmp_path):
    target = tmp_path / "victim"
    target.write_text("keep me")
    folder = tmp_path / "mc"
    folder.mkdir()
    (folder / ".lock").symlink_to(target)
    with pytest.raises(ck.CheckpointError, match="cannot open the checkpoint lock"):
        with ck.folder_lock(folder):
            pass
    assert target.read_text() == "keep me"


def test_atomic_write_replaces_a_planted_symlink_not_its_target(tmp_path):
    target = tmp_path / "victim"
    target.write_text("keep me")
    (tmp_path / "result.json").symlink_to(target)
    atomic_write(tmp_path / "result.json", "{}")
    assert target.read_text() == "keep me"
    assert not (tmp_path / "result.json").is_symlink()
    assert (tmp_path / "result.json").read_text() == "{}"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_atomic_write_failure_keeps_the_old_file(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_writer(path) as fh:
            fh.write(b"new, half")
            raise RuntimeError("killed mid-write")
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def test_concurrent_writers_never_collide(tmp_path):
    path = tmp_path / "result.json"
    code = textwrap.dedent(f"""
        import json, sys
        from startrack_jax.files import atomic_write, atomic_writer
        for i in range(100):
            atomic_write({str(path)!r}, json.dumps(dict(writer=int(sys.argv[1]), i=i)))
    """)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(k)]) for k in range(3)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0, 0]
    assert json.loads(path.read_text())["i"] == 99
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_manifest_written_atomically(tmp_path):
    ck.open_folder(tmp_path, FP, dict(seed=1))
    assert json.loads((tmp_path / "manifest.json").read_text()) == dict(fingerprint=FP, seed=1)
    assert ck.open_folder(tmp_path, FP, {}) == {}
    with pytest.raises(ck.CheckpointError, match="another setup or seed"):
        ck.open_folder(tmp_path, "0" * 64, {})


def test_planted_tmp_file_is_never_followed(tmp_path):
    Path(tmp_path / "result.json.tmp").symlink_to(tmp_path / "victim")
    atomic_write(tmp_path / "result.json", "{}")
    assert not (tmp_path / "victim").exists()
