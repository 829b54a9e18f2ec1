"""The 2MASS reader's block parser (numpy's C ``loadtxt``) gives exactly what the record-by-record
parser gives, or declines: the record parser is its specification, on plain files and on
records with tricky fields (hypothesis)."""

from __future__ import annotations

import gzip
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from startrack_jax.catalog import fixed_width, twomass
from startrack_jax.catalog.fixed_width import RecordError, as_paths, parse_chunks
from startrack_jax.catalog.twomass import PSC_SAMPLE_RECORD, iter_2mass

_FIELDS = PSC_SAMPLE_RECORD.split("|")
_NUMERIC = (0, 1, 6, 8, 10, 12, 14, 16)


def _record(rng: np.random.Generator) -> str:
    out = list(_FIELDS)
    out[0], out[1] = f"{rng.uniform(0, 360):.6f}", f"{rng.uniform(-90, 90):.6f}"
    for i in _NUMERIC[2:]:  # magnitudes 6, 10, 14; their errors 8, 12, 16
        value = rng.uniform(0, 17) if i in (6, 10, 14) else rng.uniform(0, 0.5)
        out[i] = "\\N" if rng.random() < 0.1 else f"{value:.3f}"
    out[18] = "".join(rng.choice(list("ABCDEFUX"), 3))
    out[21] = "".join(rng.choice(list("0pcdsb"), 3))
    return "|".join(out)


def _record_by_record(records: list[str]) -> np.ndarray:
    return np.array([twomass._parse(r) for r in records], dtype=np.float64).T


def test_block_parser_reads_plain_records_as_the_record_parser_does():
    records = [_record(np.random.default_rng(i)) for i in range(3000)]
    rows = twomass._parse_block(records)
    assert rows is not None  # plain records take the fast path
    np.testing.assert_array_equal(rows, _record_by_record(records))


def test_iter_2mass_equals_the_record_by_record_reader(tmp_path):
    path = tmp_path / "psc_aaa.gz"
    with gzip.open(path, "wt") as fh:
        rng = np.random.default_rng(0)
        fh.write("".join(_record(rng) + "\n" for _ in range(20_000)))  # 2 blocks of READ_BYTES
    fast = list(iter_2mass(path, chunk_rows=7_000))
    slow = list(
        parse_chunks(as_paths(path), twomass._parse, twomass._NAMES, 7_000, twomass._LIMITS)
    )
    assert [len(c) for c in fast] == [len(next(iter(c.values()))) for c in slow]
    for table, columns in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(table.ra, np.radians(columns["ra"]))
        np.testing.assert_array_equal(table.magnitudes["Ks"], columns["Ks"])
        np.testing.assert_array_equal(table.flags["cc_clean"], columns["cc_clean"] > 0.5)


_TRICKY_TEXT = (
    *("12.5", " 12.5", "12.5 ", "+1.5", ".5", "5.", "1e5", "-0", "1E-3", "0x10", "12.4.7"),
    *("nan", "NaN", "inf", "-Infinity", "1e999", "1_0", "", " "),
    *("0\x0c", "\x0b1.5", "2\x1f", "1\x00"),  # control characters float() would strip
    *("\\N", " \\N", "\\N\\N", "1\\N"),
    *("AAA", "AAU", "UUU", " AA", "AA ", " AU", "U A", "AAAA", "A", "000", "0 0", "c0s", "00"),
)
_TRICKY = st.sampled_from(_TRICKY_TEXT)


@settings(max_examples=300, deadline=None)
@given(
    changes=st.lists(
        st.tuples(st.integers(0, 4), st.sampled_from((*_NUMERIC, 18, 21)), _TRICKY),
        min_size=1,
        max_size=4,
    )
)
def test_block_parser_declines_or_agrees_on_tricky_fields(changes):
    _check_block(changes)


def test_block_parser_declines_or_agrees_on_every_single_tricky_field():
    for field in (*_NUMERIC, 18, 21):
        for text in _TRICKY_TEXT:
            _check_block([(2, field, text)])


def _check_block(changes: list[tuple[int, int, str]]) -> None:
    """The block parser on 5 sample records with ``changes`` (record, field, text) declines
    or gives what the record parser gives (which must then accept every record)."""
    records = [list(_FIELDS) for _ in range(5)]
    for row, field, text in changes:
        records[row][field] = text
    lines = ["|".join(r) for r in records]
    rows = twomass._parse_block(lines)
    if rows is None:
        return  # the record parser decides (and names the line of any error)
    try:
        expected = _record_by_record(lines)
    except RecordError as err:
        raise AssertionError(f"block parser accepted what the record parser refuses: {err}")
    np.testing.assert_array_equal(rows, expected)


def test_blocks_cut_anywhere_keep_values_and_line_numbers(tmp_path, monkeypatch):
    rng = np.random.default_rng(1)
    lines = [_record(rng) for _ in range(60)]
    lines[10:10] = ["", "   "]  # blank lines are skipped but counted
    good = tmp_path / "psc_aaa.gz"
    with gzip.open(good, "wt") as fh:
        fh.write("\r\n".join(lines) + "\n")
    whole = list(iter_2mass(good, chunk_rows=7))
    bad = tmp_path / "psc_aab"
    lines[40] = lines[40].replace("|", "||", 1)  # line 41: 61 fields
    bad.write_text("\n".join(lines))
    for size in (333, 777, 5000):  # a block ends mid-record, at record ends, after many
        monkeypatch.setattr(fixed_width, "READ_BYTES", size)
        cut = list(iter_2mass(good, chunk_rows=7))
        assert len(cut) == len(whole)
        for a, b in zip(cut, whole, strict=True):
            np.testing.assert_array_equal(a.ra, b.ra)
            np.testing.assert_array_equal(a.magnitudes["J"], b.magnitudes["J"])
        with pytest.raises(ValueError, match=re.escape(f"{bad}:41: expected 60")):
            list(iter_2mass(bad, chunk_rows=7))
