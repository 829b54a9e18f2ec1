"""Reader for the 2MASS All-Sky Point Source Catalog (Skrutskie et al. 2006; IRSA ``psc_*.gz``).

Layout from the 2MASS All-Sky Data Release Explanatory Supplement, sec. II.2a (PSC column
descriptions) and IRSA's ``format_psc.html``: gzipped text, one source per line, 60 fields
separated by '|', ``\\N`` for null. Fields used (0-based index): 0 ra, 1 decl [deg, ICRS]; 6 j_m,
8 j_msigcom, 10 h_m, 12 h_msigcom, 14 k_m, 16 k_msigcom [mag]; 18 ph_qual; 21 cc_flg.

Policies:

- Positions are at each source's observation epoch (1997–2001, field ``jdate``), without proper
  motion; the table's epoch is the nominal J2000.0, so a star moves by |μ|·≲3 yr against it.
- Magnitudes "J", "H", "Ks" with errors from ``*_msigcom`` (total photometric uncertainty).
  Null fields are NaN, and so is a magnitude whose ph_qual letter is "U": 2MASS then lists a
  95 % confidence upper limit, not a measurement. Any other field must be a finite number in
  its range (``fixed_width``), else the read fails naming file, line and field.
- Flags: ``ph_qual_A_all`` (ph_qual == "AAA") and ``cc_clean`` (cc_flg == "000": no artefact
  contamination or confusion in any band).
- ids are running row numbers from 0 across the files in the order given (stable only for the
  same file list); parallax and proper motion are NaN.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from .fixed_width import (
    DEC_DEG,
    MAGNITUDE,
    MAGNITUDE_ERROR,
    NULL,
    RA_DEG,
    CatalogError,
    RecordError,
    as_paths,
    number,
    parse_chunks,
    split,
)
from .table import StarTable, concatenate

TWOMASS_EPOCH = 2000.0  # nominal: the survey observed 1997–2001
_FIELDS = 60
# The first record of psc_aaa.gz (as quoted in astrometry.net's 2MASS reader test): a template
# for writing files in the exact PSC layout (tests, benchmarks, users' fixtures).
PSC_SAMPLE_RECORD = (
    "1.119851|-89.91861|0.11|0.06|90|00042876-8955069 |12.467|0.018|0.021|359.4|12.131|0.025|"
    "0.026|224.7|11.963|0.023|0.025|133.7|AAA|222|111|000|666666|37.2|245|1329023254|0|0|"
    "1101364107|s|2000-09-22|64|302.951|-27.208|1.6|2451809.7124|1.07|1.18|0.81|12.481|0.014|"
    "12.112|0.028|11.98|0.012|332|251|sw|1|1|0|\\N|\\N|\\N|\\N|0|\\N|59038|1357874|267"
)
_RA, _DEC, _PH_QUAL, _CC_FLG = 0, 1, 18, 21
# (band, magnitude field, error field); ph_qual holds one letter per band in this order
_BANDS = (("J", 6, 8), ("H", 10, 12), ("Ks", 14, 16))
_NAMES = ("ra", "dec", "J", "e_J", "H", "e_H", "Ks", "e_Ks", "ph_qual_A_all", "cc_clean")
_LIMITS = dict(
    ra=RA_DEG,
    dec=DEC_DEG,
    J=MAGNITUDE,
    e_J=MAGNITUDE_ERROR,
    H=MAGNITUDE,
    e_H=MAGNITUDE_ERROR,
    Ks=MAGNITUDE,
    e_Ks=MAGNITUDE_ERROR,
)


def _parse(record: str) -> tuple[float | bool, ...]:
    fields = split(record, _FIELDS)
    ra, dec = number(fields[_RA], "ra"), number(fields[_DEC], "decl")
    if np.isnan(ra) or np.isnan(dec):
        raise RecordError("null position")
    ph_qual = fields[_PH_QUAL].strip()
    photometry: list[float] = []
    for i, (band, mag, err) in enumerate(_BANDS):
        m = number(fields[mag], f"{band} magnitude")
        e = number(fields[err], f"{band} msigcom")
        photometry += [np.nan if ph_qual[i : i + 1] == "U" else m, e]
    return (ra, dec, *photometry, ph_qual == "AAA", fields[_CC_FLG].strip() == "000")


_COLUMNS = (_RA, _DEC, 6, 8, 10, 12, 14, 16, _PH_QUAL, _CC_FLG)
_BLOCK_DTYPE = np.dtype([(f"f{i}", "f8") for i in range(8)] + [("q", "U8"), ("cc", "U8")])
# bytes a plain block may hold: printable ASCII but '_' (float() reads "1_0") and the padding
# and record separators; control characters are what float() strips but number refuses
_PLAIN = bytes(c for c in range(128) if (32 <= c < 127 and c != ord("_")) or c in b"\t\n\r")


def _fields_per_record_are(data: bytes, count: int) -> bool:
    """Whether every ``\\n``-separated record of ``data`` has ``count`` '|'-separated fields."""
    codes = np.frombuffer(data, dtype=np.uint8)
    starts = np.concatenate([[0], np.flatnonzero(codes == ord("\n")) + 1])
    per_record = np.add.reduceat(codes == ord("|"), starts, dtype=np.int32)
    return bool(np.all(per_record == count - 1))


def _parse_block(records: list[str]) -> np.ndarray | None:
    """``_parse`` of every record at once by numpy's C ``loadtxt``, rows ``(10, n)``; None
    (then ``_parse`` runs record by record and names the line) unless every record is plain:
    60 fields, no text that Python's ``float`` reads but ``number`` refuses (``nan``, ``inf``,
    ``_``, control characters other than padding), no blank, padded or overflowing number, no
    null position, ph_qual of exactly 3 letters and cc_flg of 3 letters or digits."""
    text = "\n".join(records)
    data = text.encode("ascii")
    if not _fields_per_record_are(data, _FIELDS) or data.translate(None, _PLAIN):
        return None
    if b"nan" in data.lower():  # loadtxt reads it as NaN, which would pass for a null
        return None
    try:
        table = np.loadtxt(
            io.StringIO(text.replace(NULL, "nan")),
            delimiter="|",
            usecols=_COLUMNS,
            dtype=_BLOCK_DTYPE,
            comments=None,
            quotechar=None,
            ndmin=1,
        )
    except ValueError:
        return None
    values, quality, cc = np.stack([table[f"f{i}"] for i in range(8)]), table["q"], table["cc"]
    if (
        np.isinf(values).any()  # "inf", "1e999"
        or np.isnan(values[:2]).any()
        or (np.char.str_len(quality) != 3).any()
        or (np.char.str_len(cc) != 3).any()
        or not np.char.isalpha(quality).all()
        or not np.char.isalnum(cc).all()
    ):
        return None
    letters = quality.astype("S3").view("S1").reshape(-1, 3)
    values[2::2] = np.where(letters.T == b"U", np.nan, values[2::2])  # an upper limit: NaN
    flags = [(letters == b"A").all(axis=1), cc == "000"]
    return np.vstack([values, np.array(flags, dtype=np.float64)])


def iter_2mass(
    paths: str | Path | Iterable[str | Path], chunk_rows: int = 1_000_000
) -> Iterator[StarTable]:
    """Stream PSC files (gzip or plain) as ``StarTable`` chunks of exactly ``chunk_rows`` rows
    (the last may be shorter); chunks run across file boundaries.

    Files are read line by line and only the chunk being filled is held, so memory stays
    bounded (≈ 120 MB per million ``chunk_rows``) for all 470 992 970 sources.

    Raises:
        ValueError: (``CatalogError``) naming file and line, for a record without 60 fields, a
            non-numeric, non-finite or out-of-range field or a null position.
    """
    start = 0
    for c in parse_chunks(as_paths(paths), _parse, _NAMES, chunk_rows, _LIMITS, _parse_block):
        n = len(c["ra"])
        nan = np.full(n, np.nan)
        yield StarTable(
            catalog="2mass",
            ids=np.arange(start, start + n, dtype=np.int64),
            ra=np.radians(c["ra"]),
            dec=np.radians(c["dec"]),
            epoch=TWOMASS_EPOCH,
            pm_ra=nan,
            pm_dec=nan.copy(),
            parallax=nan.copy(),
            magnitudes={band: c[band] for band, _, _ in _BANDS},
            magnitude_errors={band: c[f"e_{band}"] for band, _, _ in _BANDS},
            flags={"ph_qual_A_all": c["ph_qual_A_all"] > 0.5, "cc_clean": c["cc_clean"] > 0.5},
        )
        start += n


def load_2mass(paths: str | Path | Iterable[str | Path]) -> StarTable:
    """Read PSC files into one ``StarTable``: for small files or extracts only (the full PSC
    would need tens of GB; stream it with ``iter_2mass`` instead)."""
    tables = list(iter_2mass(paths))
    if not tables:
        raise CatalogError(f"{paths}: no records")
    return concatenate(tables)
