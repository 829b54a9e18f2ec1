"""Helpers shared by the text-catalogue readers (Hipparcos I/239 and I/311, Tycho-2 I/259, 2MASS
PSC): the one place where catalogue fields are converted and checked.

A reader supplies one function that turns a record (a line without its terminator) into a tuple
of floats, raising ``RecordError`` if the record is malformed (and optionally a block parser
that does the same for many records at once, or declines); ``parse_chunks`` streams plain or
gzip files, a few MB at a time, through it into bounded numpy chunks, checks every column
against its ``Limit`` (range, integrality) and adds the file name and line number to the
error. Fields are cut by byte
position (``cut``, ``check_separators``) or split on a delimiter (``split``), and converted by
``number``.

Validation policy (RELIABILITY.md): a field is either blank (or the null marker ``\\N``), which
becomes NaN — the published catalogues have blank fields, and every reader documents which
blanks it accepts — or a plain decimal number in Fortran/CDS syntax (``-1.5``, ``.5``, ``1e3``).
Everything else is an error naming ``file:line`` and the field: ``nan``, ``inf``, overflow to
infinity, Python-only syntax (``1_2.1``, non-ASCII digits), non-ASCII bytes, and values outside
the column's ``Limit``. A truncated or corrupt gzip file is an error naming the file.
"""

from __future__ import annotations

import gzip
import io
import math
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import UsageError

NULL = r"\N"  # the PostgreSQL null marker used by the 2MASS PSC files
_GZIP_MAGIC = b"\x1f\x8b"

Parser = Callable[[str], Sequence[float] | None]
BlockParser = Callable[[list[str]], np.ndarray | None]


class Limit(NamedTuple):
    """The physically possible values of a column: ``lo ≤ x ≤ hi`` (NaN = blank is allowed
    here; readers that need a value check for blanks themselves), integer if ``integer``."""

    lo: float
    hi: float
    integer: bool = False


# Ranges shared by every reader. RA may equal 360° (2π): a value just below rounded to the
# catalogue's precision; it is the same direction as 0.
RA_DEG = Limit(0.0, 360.0)
DEC_DEG = Limit(-90.0, 90.0)
RA_RAD = Limit(0.0, 2.0 * math.pi)
DEC_RAD = Limit(-math.pi / 2, math.pi / 2)
MAGNITUDE = Limit(-30.0, 40.0)  # the Sun is −26.7; nothing catalogued is fainter than 40
MAGNITUDE_ERROR = Limit(0.0, 10.0)
COLOUR = Limit(-20.0, 20.0)  # Hipparcos V−I reaches 9
PROPER_MOTION = Limit(-1e5, 1e5)  # mas/yr; Barnard's star has 1.03e4
PARALLAX = Limit(-1e4, 1e4)  # mas; Proxima has 768, Hipparcos has negative ones (noise)


class RecordError(ValueError):
    """A malformed record; ``parse_chunks`` re-raises it as ``UsageError("file:line: ...")``."""


class CatalogError(UsageError):
    """A catalogue file that cannot be read as its documented format (names the file)."""


def open_binary(path: Path):
    """Open ``path`` for reading bytes, decompressing gzip files (recognised by their magic)."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == _GZIP_MAGIC:  # buffered: line iteration in C, not GzipFile's Python readline
        return io.BufferedReader(gzip.GzipFile(path, "rb"), buffer_size=1 << 20)
    return open(path, "rb")


PADDING = " \t\r\n"  # what pads a field of an ASCII fixed-width record


def number(text: str, label: str) -> float:
    """The value of a numeric field; NaN if it is blank or the null marker ``\\N``.

    Raises:
        RecordError: for anything but a finite decimal number padded with ``PADDING``
            (``nan``, ``inf``, ``1e999``, ``1_2.1``, non-ASCII digits, control characters,
            text).
    """
    field = text.strip(PADDING)
    if not field or field == NULL:
        return math.nan
    try:
        value = float(field)
    except ValueError:
        value = math.nan
    # float() itself strips whitespace beyond PADDING (form feed, vertical tab, \x1c–\x1f):
    # isprintable refuses those control characters
    if not math.isfinite(value) or "_" in field or not (field.isascii() and field.isprintable()):
        raise RecordError(f"bad {label} field {text!r}")
    return value


def cut(record: str, first: int, last: int) -> str:
    """Bytes ``first``–``last`` of a record (1-based, inclusive, as in a CDS ReadMe)."""
    return record[first - 1 : last]


def cut_numbers(record: str, layout: Sequence[tuple[str, int, int]]) -> tuple[float, ...]:
    """The numeric fields ``(label, first byte, last byte)`` of a fixed-width record."""
    return tuple(number(cut(record, first, last), label) for label, first, last in layout)


_PLAIN_BYTE = np.zeros(256, bool)  # what a plain fixed-width decimal is made of
_PLAIN_BYTE[list(b" +-.0123456789")] = True


def plain_numbers(
    records: list[str], layout: Sequence[tuple[str, int, int]], length: int
) -> np.ndarray | None:
    """``cut_numbers`` of every record at once (numpy), rows ``(len(layout), n)``, or None — then
    the reader parses record by record and names the line — unless every record has at least
    ``length`` bytes and every field is blank (NaN) or plain: blanks around one run made of an
    optional leading sign, 1–15 digits and at most one point.

    A plain decimal is its digits as an integer m < 10¹⁵ < 2⁵³ divided by 10^d (d digits after
    the point): both exact doubles, so the one rounding of the division is the correctly
    rounded value ``float`` gives (Clinger's fast path; the tests compare the two on the
    published catalogues and on tricky fields)."""
    if not records or min(map(len, records)) < length:
        return None
    text = "".join(record[:length] for record in records)  # ASCII: ``_lines`` decoded it
    raw = np.frombuffer(text.encode("ascii"), np.uint8).reshape(len(records), length)
    columns = np.ascontiguousarray(raw.T)  # byte position first: reductions run along rows
    rows = np.empty((len(layout), len(records)))
    every = np.arange(len(records))
    for row, (_, first, last) in zip(rows, layout, strict=True):
        field = columns[first - 1 : last]  # (width, n)
        if not _PLAIN_BYTE[field].all():
            return None
        filled = field != ord(" ")
        runs = filled[0] + np.sum(filled[1:] & ~filled[:-1], axis=0)
        minus = field == ord("-")
        sign = minus | (field == ord("+"))
        leading_sign = sign[np.argmax(filled, axis=0), every]
        point = field == ord(".")
        digit = (field >= ord("0")) & (field <= ord("9"))
        n_digits = np.sum(digit, axis=0)
        blank = runs == 0
        plain = (runs == 1) & (np.sum(point, axis=0) <= 1) & (n_digits > 0) & (n_digits <= 15)
        if not np.all(blank | (plain & (np.sum(sign, axis=0) == leading_sign))):
            return None
        after = np.cumsum(digit[::-1], axis=0)[::-1] - digit  # digits right of each byte
        mantissa = np.sum(np.where(digit, field - ord("0"), 0) * 10**after, axis=0)
        decimals = np.sum(np.where(point, after, 0), axis=0)
        value = mantissa / 10.0**decimals
        row[:] = np.where(blank, np.nan, np.where(np.any(minus, axis=0), -value, value))
    return rows


def check_separators(record: str, length: int, separators: Sequence[int], sep: str = "|") -> None:
    """Require a fixed-width record of exactly ``length`` bytes with ``sep`` at ``separators``
    (1-based byte positions)."""
    if len(record) != length:
        raise RecordError(f"record is {len(record)} bytes long, expected {length}")
    for pos in separators:
        if record[pos - 1] != sep:
            raise RecordError(f"expected {sep!r} at byte {pos}, found {record[pos - 1]!r}")


def split(record: str, count: int, sep: str = "|") -> list[str]:
    """The ``count`` fields of a delimited record."""
    fields = record.split(sep)
    if len(fields) != count:
        raise RecordError(f"expected {count} {sep!r}-separated fields, found {len(fields)}")
    return fields


def as_paths(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """One path, or several read in order, as a list."""
    if isinstance(paths, (str, Path)):
        return [Path(paths)]
    return [Path(p) for p in paths]


def first_violation(
    columns: Mapping[str, np.ndarray], limits: Mapping[str, Limit]
) -> tuple[int, str] | None:
    """``(row, message)`` of the first value outside its column's limit, or None."""
    first: tuple[int, str] | None = None
    for name, lim in limits.items():
        col = columns[name]
        bad = ~(np.isnan(col) | ((col >= lim.lo) & (col <= lim.hi)))
        if lim.integer:
            bad |= ~np.isnan(col) & (col != np.round(col))
        rows = np.flatnonzero(bad)
        if rows.size and (first is None or rows[0] < first[0]):
            kind = "an integer in" if lim.integer else "in"
            first = (
                int(rows[0]),
                f"field {name} = {col[rows[0]]!r} is not {kind} [{lim.lo:g}, {lim.hi:g}]",
            )
    return first


#: Bytes read at a time: a block of records is what lies between two such reads' newlines.
READ_BYTES = 1 << 22


def _record_blocks(paths: Iterable[Path]) -> Iterator[tuple[Path, np.ndarray, list[str]]]:
    """``(path, line numbers, records)`` of the non-blank lines of ``paths`` (without their line
    terminators), in order, a few MB at a time; a block lies within one file."""
    for path in paths:
        with open_binary(path) as fh:
            lineno, pending = 0, b""
            try:
                while True:
                    data = fh.read(READ_BYTES)
                    last = not data
                    data = pending + data
                    cut = len(data) if last else data.rfind(b"\n") + 1
                    block, pending = data[:cut], data[cut:]
                    if block:
                        yield path, *_lines(path, block, lineno)
                        lineno += block.count(b"\n") + (not block.endswith(b"\n"))
                    if last:
                        break
            except (EOFError, gzip.BadGzipFile, zlib.error) as err:
                raise CatalogError(
                    f"{path}: truncated or corrupt gzip file after line {lineno} ({err})"
                ) from None


def _lines(path: Path, block: bytes, before: int) -> tuple[np.ndarray, list[str]]:
    """The line numbers and the non-blank records of ``block``, whose first line is line
    ``before + 1`` of ``path``; a non-ASCII byte is an error naming its line and byte."""
    try:
        text = block.decode("ascii")
    except UnicodeDecodeError as err:
        start = block.rfind(b"\n", 0, err.start) + 1
        line = before + block.count(b"\n", 0, err.start) + 1
        raise CatalogError(
            f"{path}:{line}: non-ASCII byte {block[err.start]:#04x} at byte "
            f"{err.start - start + 1} (catalogues are ASCII)"
        ) from None
    records = text.split("\n")
    if text.endswith("\n"):
        records.pop()
    if "\r" in text:
        records = [record.rstrip("\r") for record in records]
    numbers = np.arange(before + 1, before + 1 + len(records))
    if not all(records) or any(map(str.isspace, records)):
        keep = np.array([bool(record.strip()) for record in records], dtype=bool)
        records = [record for record, kept in zip(records, keep, strict=True) if kept]
        numbers = numbers[keep]
    return numbers, records


def _parsed(
    path: Path,
    numbers: np.ndarray,
    records: list[str],
    parse: Parser,
    parse_block: BlockParser | None,
    width: int,
) -> tuple[np.ndarray, np.ndarray, CatalogError | None]:
    """Rows ``(width, n)`` of the ``records`` that ``parse`` keeps, their line ``numbers``, and
    the error of the first malformed record (the rows stop before it; None if there is none).
    ``parse_block`` is tried first; where it declines (None), ``parse`` runs record by
    record."""
    if parse_block is not None:
        rows = parse_block(records)
        if rows is not None:
            return rows, numbers, None
    kept, out, error = [], [], None
    for lineno, record in zip(numbers.tolist(), records, strict=True):
        try:
            row = parse(record)
        except RecordError as err:
            error = CatalogError(f"{path}:{lineno}: {err}")
            break
        if row is not None:
            kept.append(lineno)
            out.append(row)
    rows = np.array(out, dtype=np.float64).reshape(len(out), width).T
    return rows, np.array(kept, dtype=np.int64), error


def parse_chunks(
    paths: Iterable[Path],
    parse: Parser,
    names: Sequence[str],
    chunk_rows: int,
    limits: Mapping[str, Limit] | None = None,
    parse_block: BlockParser | None = None,
) -> Iterator[dict[str, np.ndarray]]:
    """Stream the records of ``paths`` through ``parse`` into chunks of at most ``chunk_rows``.

    ``parse`` returns one float per name, or None to skip the record. Each chunk maps every
    name to a float64 array; only the chunk being filled is held, so memory stays bounded.
    Every column named in ``limits`` is checked before its chunk is yielded.

    ``parse_block`` (optional, for speed): given a block of records (``READ_BYTES`` of text),
    it returns their rows ``(len(names), n)`` — exactly what ``parse`` would give for each,
    none skipped — or None wherever it cannot vouch for that (anything unusual), and then
    ``parse`` decides record by record: errors and values are ``parse``'s either way.

    Raises:
        CatalogError: ``"<file>:<line>: <reason>"`` for the first malformed record or value
            out of range; ``"<file>: ..."`` for a truncated gzip file.
    """
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be positive, got {chunk_rows}")
    limits = dict(limits or {})
    unknown = set(limits) - set(names)
    if unknown:
        raise ValueError(f"limits for unknown columns {sorted(unknown)}")
    buf = np.empty((len(names), chunk_rows))
    lines = np.empty(chunk_rows, np.int64)  # line number of each buffered row
    files: list[Path] = []  # file of each buffered row, run-length: (first row, path)
    starts: list[int] = []

    def finish(columns: np.ndarray) -> dict[str, np.ndarray]:
        chunk = dict(zip(names, columns, strict=True))
        bad = first_violation(chunk, limits)
        if bad is not None:
            row = bad[0]
            path = files[int(np.searchsorted(starts, row, side="right")) - 1]
            raise CatalogError(f"{path}:{lines[row]}: {bad[1]}")
        return chunk

    n = 0
    for path, numbers, records in _record_blocks(paths):
        if not records:  # a block of blank lines
            continue
        rows, numbers, error = _parsed(path, numbers, records, parse, parse_block, len(names))
        done = 0
        while done < len(numbers):
            take = min(chunk_rows - n, len(numbers) - done)
            if not files or files[-1] is not path:  # one Path object per file
                files.append(path)
                starts.append(n)
            buf[:, n : n + take] = rows[:, done : done + take]
            lines[n : n + take] = numbers[done : done + take]
            n += take
            done += take
            if n == chunk_rows:
                yield finish(buf)
                buf, n, files, starts = np.empty((len(names), chunk_rows)), 0, [], []
        if error is not None:  # after the chunks completed before the bad record
            raise error
    if n:
        yield finish(buf[:, :n].copy())
