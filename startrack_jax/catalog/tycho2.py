"""Reader for Tycho-2 (Høg et al. 2000; CDS I/259 ``catalog.dat`` and ``suppl_1.dat``).

Layouts from the I/259 ReadMe ("Byte-by-byte Description" of the main file, which CDS names
``tyc2.dat``, and of ``suppl_1.dat``) and the Tycho-2 CD's ``format.txt`` (same bytes). Records
are fixed-width with '|' at fixed bytes (TYC1–TYC3 form one field); bytes used (1-based):

- ``catalog.dat`` (206 bytes): TYC1 1–4, TYC2 6–10, TYC3 12, pflag 14 [ PX], mRAdeg 16–27,
  mDEdeg 29–40 [deg, ICRS, mean position brought to epoch J2000.0], pmRA 42–48 (μ_α cos δ),
  pmDE 50–56 [mas/yr], BTmag 111–116, e_BTmag 118–122, VTmag 124–129, e_VTmag 131–135 [mag],
  RAdeg 153–164, DEdeg 166–177 [observed position, deg, ICRS], EpRA-1990 179–182 [yr].
- ``suppl_1.dat`` (122 bytes; Hipparcos and Tycho-1 stars missing from the main file): TYC1 1–4,
  TYC2 6–10, TYC3 12, RAdeg 16–27, DEdeg 29–40 [deg, ICRS, epoch J1991.25], pmRA 42–48, pmDE
  50–56 [mas/yr, blank for Tycho-1 stars], mflag 82 [ BVH], BTmag 84–89, e_BTmag 91–95, VTmag
  97–102, e_VTmag 104–108 [mag].

Policies (the table's epoch is J2000.0; ids are TYC1·10⁶ + TYC2·10 + TYC3):

- pflag 'X' rows (no mean position, no proper motion) are kept at their observed Tycho-2
  position (epoch 1990 + EpRA-1990 ≈ J1991.5) with NaN proper motion.
- Supplement-1 rows with a proper motion are moved from J1991.25 to J2000.0 along it (``_move``);
  those without one stay at J1991.25.
- Flag ``observed_epoch`` marks the rows left at their observation epoch: their J2000 position
  is off by |μ|·(2000 − epoch), unknown but typically tens of mas. Flag ``supplement`` marks
  supplement-1 rows.
- For supplement mflag 'H' the VTmag field holds Hp: it is stored as band "Hp" (present in
  every chunk, NaN elsewhere) and VT is NaN. Blank magnitudes are NaN; BT−VT comes from
  ``StarTable.colour``; parallax is NaN.
- Blank fields (photometry, proper motions of pflag-X and Tycho-1 rows) are NaN; a non-blank
  field must be a finite number in its range (``fixed_width``: RA in [0°, 360°], Dec in
  [−90°, 90°], magnitudes in [−30, 40], …), else the read fails naming file, line and field.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from .fixed_width import (
    DEC_DEG,
    MAGNITUDE,
    MAGNITUDE_ERROR,
    PROPER_MOTION,
    RA_DEG,
    CatalogError,
    Limit,
    RecordError,
    as_paths,
    check_separators,
    cut,
    cut_numbers,
    parse_chunks,
)
from .hipparcos2 import HIPPARCOS_EPOCH
from .table import MAS, StarTable, concatenate

TYCHO2_EPOCH = 2000.0

# (label, first byte, last byte), 1-based inclusive, from the I/259 ReadMe
_TYC = (("TYC1", 1, 4), ("TYC2", 6, 10), ("TYC3", 12, 12))  # same bytes in both files
_MAIN_LENGTH = 206
_MAIN_SEPARATORS = (
    13,
    15,
    28,
    41,
    49,
    57,
    61,
    65,
    70,
    75,
    83,
    91,
    94,
    98,
    102,
    106,
    110,
    117,
    123,
    130,
    136,
    140,
    142,
    152,
    165,
    178,
    183,
    188,
    194,
    200,
    202,
)
_MAIN_PFLAG = 14
_MAIN_MEAN = (("mRAdeg", 16, 27), ("mDEdeg", 29, 40))
_MAIN_OBSERVED = (("RAdeg", 153, 164), ("DEdeg", 166, 177), ("EpRA-1990", 179, 182))
_MAIN_REST = (
    ("pmRA", 42, 48),
    ("pmDE", 50, 56),
    ("BTmag", 111, 116),
    ("e_BTmag", 118, 122),
    ("VTmag", 124, 129),
    ("e_VTmag", 131, 135),
)
_SUPPL_LENGTH = 122
_SUPPL_SEPARATORS = (13, 15, 28, 41, 49, 57, 63, 69, 75, 81, 83, 90, 96, 103, 109, 113, 115)
_SUPPL_MFLAG = 82
_SUPPL_REST = (
    ("RAdeg", 16, 27),
    ("DEdeg", 29, 40),
    ("pmRA", 42, 48),
    ("pmDE", 50, 56),
    ("BTmag", 84, 89),
    ("e_BTmag", 91, 95),
    ("VTmag", 97, 102),
    ("e_VTmag", 104, 108),
)

_NAMES = (
    "tyc1",
    "tyc2",
    "tyc3",
    "ra",
    "dec",
    "epoch",
    "pm_ra",
    "pm_dec",
    "bt",
    "e_bt",
    "vt",
    "e_vt",
    "hp",
    "supplement",
)
# TYC1 1–9537, TYC2 1–12121, TYC3 1–4 (I/259 ReadMe); epoch: 1990 + EpRA-1990 (0.8–2.3 yr) or
# a catalogue epoch
_LIMITS = dict(
    tyc1=Limit(1, 9999, integer=True),
    tyc2=Limit(1, 99999, integer=True),
    tyc3=Limit(1, 9, integer=True),
    ra=RA_DEG,
    dec=DEC_DEG,
    epoch=Limit(1985.0, 2000.0),
    pm_ra=PROPER_MOTION,
    pm_dec=PROPER_MOTION,
    bt=MAGNITUDE,
    e_bt=MAGNITUDE_ERROR,
    vt=MAGNITUDE,
    e_vt=MAGNITUDE_ERROR,
    hp=MAGNITUDE,
)


def _tyc(record: str) -> tuple[float, ...]:
    tyc = cut_numbers(record, _TYC)
    if np.isnan(tyc).any():
        raise RecordError("blank TYC identifier")
    return tyc


def _require_position(ra: float, dec: float) -> None:
    if np.isnan(ra) or np.isnan(dec):
        raise RecordError("blank position")


def _parse_main(record: str) -> tuple[float, ...]:
    check_separators(record, _MAIN_LENGTH, _MAIN_SEPARATORS)
    tyc = _tyc(record)
    pflag = cut(record, _MAIN_PFLAG, _MAIN_PFLAG)
    if pflag == "X":
        ra, dec, epoch_1990 = cut_numbers(record, _MAIN_OBSERVED)
        epoch = 1990.0 + epoch_1990
    elif pflag in (" ", "P"):
        ra, dec = cut_numbers(record, _MAIN_MEAN)
        epoch = TYCHO2_EPOCH
    else:
        raise RecordError(f"unknown pflag {pflag!r}")
    _require_position(ra, dec)
    pm_ra, pm_dec, bt, e_bt, vt, e_vt = cut_numbers(record, _MAIN_REST)
    return (*tyc, ra, dec, epoch, pm_ra, pm_dec, bt, e_bt, vt, e_vt, np.nan, 0.0)


def _parse_supplement(record: str) -> tuple[float, ...]:
    check_separators(record, _SUPPL_LENGTH, _SUPPL_SEPARATORS)
    tyc = _tyc(record)
    ra, dec, pm_ra, pm_dec, bt, e_bt, vt, e_vt = cut_numbers(record, _SUPPL_REST)
    _require_position(ra, dec)
    hp = np.nan
    if cut(record, _SUPPL_MFLAG, _SUPPL_MFLAG) == "H":  # the VT field holds Hp
        hp, vt, e_vt = vt, np.nan, np.nan
    return (*tyc, ra, dec, HIPPARCOS_EPOCH, pm_ra, pm_dec, bt, e_bt, vt, e_vt, hp, 1.0)


def _move(
    ra: np.ndarray, dec: np.ndarray, pm_ra: np.ndarray, pm_dec: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions [rad] moved ``dt`` years along their proper motions [rad/yr]: the unit vector
    travels in the tangent plane and is renormalised (no parallax or radial velocity, which
    changes positions by far less than 1 mas over the 8.75 yr used here)."""
    sa, ca, sd, cd = np.sin(ra), np.cos(ra), np.sin(dec), np.cos(dec)
    x = cd * ca - dt * (pm_ra * sa + pm_dec * sd * ca)
    y = cd * sa + dt * (pm_ra * ca - pm_dec * sd * sa)
    z = sd + dt * pm_dec * cd
    return np.mod(np.arctan2(y, x), 2.0 * np.pi), np.arctan2(z, np.hypot(x, y))


def _table(c: dict[str, np.ndarray]) -> StarTable:
    ra, dec = np.radians(c["ra"]), np.radians(c["dec"])
    pm_ra, pm_dec = c["pm_ra"] * MAS, c["pm_dec"] * MAS
    off_epoch = c["epoch"] != TYCHO2_EPOCH
    move = off_epoch & np.isfinite(pm_ra) & np.isfinite(pm_dec)
    ra[move], dec[move] = _move(
        ra[move], dec[move], pm_ra[move], pm_dec[move], TYCHO2_EPOCH - c["epoch"][move]
    )
    tyc1, tyc2, tyc3 = (c[k].astype(np.int64) for k in ("tyc1", "tyc2", "tyc3"))
    return StarTable(
        catalog="tycho2",
        ids=tyc1 * 1_000_000 + tyc2 * 10 + tyc3,
        ra=ra,
        dec=dec,
        epoch=TYCHO2_EPOCH,
        pm_ra=pm_ra,
        pm_dec=pm_dec,
        parallax=np.full(len(ra), np.nan),
        magnitudes={"BT": c["bt"], "VT": c["vt"], "Hp": c["hp"]},
        magnitude_errors={"BT": c["e_bt"], "VT": c["e_vt"]},
        flags={"observed_epoch": off_epoch & ~move, "supplement": c["supplement"] > 0.5},
    )


def iter_tycho2(
    path: str | Path | Iterable[str | Path], chunk_rows: int = 100_000
) -> Iterator[StarTable]:
    """Stream the Tycho-2 main catalogue as ``StarTable`` chunks of at most ``chunk_rows``.

    Args:
        path: ``catalog.dat``, or its pieces in order (CDS: ``tyc2.dat.00`` … ``.19``); plain
            or gzip.
        chunk_rows: rows per chunk; only one chunk is built at a time.

    Raises:
        ValueError: (``CatalogError``) naming file and line, for a record of the wrong length,
            a misplaced '|', a non-numeric, non-finite or out-of-range field, or a missing TYC
            identifier or position.
    """
    for chunk in parse_chunks(as_paths(path), _parse_main, _NAMES, chunk_rows, _LIMITS):
        yield _table(chunk)


def load_tycho2(
    path: str | Path | Iterable[str | Path], supplement: str | Path | None = None
) -> StarTable:
    """Read the Tycho-2 main catalogue (and ``suppl_1.dat`` if given) into one ``StarTable``.

    See the module docstring for the epoch policy and ``iter_tycho2`` for the errors.
    """
    tables = list(iter_tycho2(path))
    if supplement is not None:
        chunks = parse_chunks([Path(supplement)], _parse_supplement, _NAMES, 100_000, _LIMITS)
        tables += [_table(chunk) for chunk in chunks]
    if not tables:
        raise CatalogError(f"{path}: no records")
    return concatenate(tables)
