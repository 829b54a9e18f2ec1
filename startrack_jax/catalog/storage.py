"""Storage catalogue (``.cat``) and working catalogue (thesis §4.2.3, app. D, Tables D.1–D.2).

The storage catalogue is the compact file READCAT/PROC_CAT write: a 48-byte header, then one
16-byte record per star (monochrome, Table D.1) or one 20-byte record (colour, Table D.2). The
thesis gives the record fields, their order, types and scaling, but not the byte order, the
header's contents, the check code or the meaning of the flag bits; those are defined here.

Byte order: little-endian throughout (the thesis does not say; chosen here).

Record (Table D.1, offsets in bytes; Table D.2 appends the last two fields):

====  ======  =====================================================================
 0    uint8   flags: bit 0 (0x01) ``merged`` — the entry is the photometric centre of
              several source entries merged by PROC_CAT (§4.2.2); bit 1 (0x02)
              ``multiple`` — the source flags the entry as (part of) a binary/multiple
              system. Bits 2–7 are reserved and must be 0.
 1    uint8   chksum: CRC-8 (polynomial 0x07, initial value 0, not reflected, no final
              XOR; "CRC-8/SMBUS") of the record's other bytes in file order (byte 0, then
              bytes 2 to the end). It detects every change confined to one byte.
 2    int16   ml (mono) / mv (colour): magnitude in milli-magnitudes, −30000…+30000.
 4    uint32  ID: star identifier within the source catalogue (0 … 2³²−1); the source
              catalogue itself is named in the header (one source per file).
 8    uint32  RA: right ascension, 0 = 0°, 78000000h = 360° (values ≥ 78000000h are
              reserved); resolution 360°/78000000h ≈ 3.12 nrad ≈ 0.64 mas.
12    uint32  dec: co-declination 90° − δ, 0 = +90°, 78000000h = −90° (values above are
              reserved); resolution 180°/78000000h ≈ 1.56 nrad ≈ 0.32 mas.
16    int16   B_V: first colour index [milli-mag], −30000…+30000 (colour only).
18    int16   V_I: second colour index [milli-mag], −30000…+30000 (colour only).
====  ======  =====================================================================

Header (48 bytes; "a field in the file header" tells the two formats apart, app. D.4):

====  ======  =====================================================================
 0    4s      magic ``b"SCAT"``
 4    uint8   format version, 1
 5    uint8   format: 0 monochrome (Table D.1), 1 colour (Table D.2)
 6    uint16  record size: 16 (monochrome) or 20 (colour)
 8    uint32  number of records n
12    uint32  CRC-32 (zlib) of the n·size record bytes
16    float64 epoch of the positions [Julian year]; positions are stored as given,
              not propagated
24    8s      source catalogue name (``StarTable.catalog``), ASCII, NUL-padded
32    2s      magnitude band (e.g. ``V``), ASCII, NUL-padded
34    4×2s    colour bands: band1, band2 of the first colour, then of the second;
              ASCII, NUL-padded; all NUL in a monochrome file
42    uint16  reserved, 0
44    uint32  CRC-32 (zlib) of header bytes 0–43
====  ======  =====================================================================

Quantisation rounds to the nearest code (half to even), never truncates, so a stored position is
within half a quantum of the input and a magnitude or colour within 0.0005 mag; an RA that
rounds to 78000000h (360°) is stored as 0. A NaN magnitude or colour is stored as the reserved
value −32768 (8000h) and read back as NaN. Writing raises ``ValueError`` for anything else that
the format cannot hold: a non-finite or out-of-range position (RA outside [0, 2π], δ outside
[−π/2, π/2]), a magnitude or colour rounding outside ±30 mag, an ID outside 0 … 2³²−1, names
too long or not ASCII. Reading raises ``ValueError`` for a wrong magic, version, format, size or
reserved field, a checksum mismatch, a file size other than 48 + n·size (truncated or trailing
bytes), and reserved values in any record field.

The working catalogue (§4.2.3.2) holds float64 unit vectors (Eq. 4.4–4.6) and magnitudes.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import atomic_write
from .table import StarTable

SCALE = 0x78000000  # code of 360° in RA and of 180° in co-declination
RA_QUANTUM = 2.0 * np.pi / SCALE  # [rad], ≈ 3.12 nrad
CODEC_QUANTUM = np.pi / SCALE  # [rad], ≈ 1.56 nrad
MILLIMAG_LIMIT = 30000
MISSING_MILLIMAG = -32768  # reserved int16 value: NaN magnitude or colour

MAGIC = b"SCAT"
VERSION = 1
HEADER_FORMAT = "<4sBBHIId8s2s2s2s2s2sHI"
HEADER_SIZE = struct.calcsize(HEADER_FORMAT)  # 48
MONO_RECORD = np.dtype(
    [
        ("flags", "u1"),
        ("chksum", "u1"),
        ("mag", "<i2"),
        ("id", "<u4"),
        ("ra", "<u4"),
        ("codec", "<u4"),
    ]
)
COLOUR_RECORD = np.dtype(MONO_RECORD.descr + [("colour1", "<i2"), ("colour2", "<i2")])
FLAG_BITS = {"merged": 0x01, "multiple": 0x02}

_RESERVED_FLAGS = 0xFF & ~sum(FLAG_BITS.values())


def _crc8_table() -> np.ndarray:
    table = np.zeros(256, np.uint8)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return table


_CRC8 = _crc8_table()


def crc8(data: np.ndarray) -> np.ndarray:
    """CRC-8/SMBUS of each row of a ``(n, m)`` uint8 array, shape ``(n,)``."""
    crc = np.zeros(len(data), np.uint8)
    for column in data.T:
        crc = _CRC8[crc ^ column]
    return crc


def _record_crc8(raw: np.ndarray) -> np.ndarray:
    return crc8(np.delete(raw, 1, axis=1))


def _name(text: str, size: int, what: str) -> bytes:
    try:
        encoded = text.encode("ascii")
    except UnicodeEncodeError:
        raise ValueError(f"{what} {text!r} is not ASCII") from None
    if len(encoded) > size or b"\0" in encoded:
        raise ValueError(f"{what} {text!r} does not fit {size} NUL-padded bytes")
    return encoded


def _unname(field: bytes, what: str) -> str:
    text = field.rstrip(b"\0")
    if b"\0" in text:
        raise ValueError(f"header: {what} field {field!r} is not NUL-padded")
    try:
        return text.decode("ascii")
    except UnicodeDecodeError:
        raise ValueError(f"header: {what} field {field!r} is not ASCII") from None


def _to_millimag(values: np.ndarray, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    code = np.rint(values * 1000.0)
    missing = np.isnan(values)
    bad = ~missing & ~(np.abs(code) <= MILLIMAG_LIMIT)
    if np.any(bad):
        raise ValueError(
            f"{what}: {np.count_nonzero(bad)} values outside ±30 mag, e.g. {values[bad][0]}"
        )
    return np.where(missing, MISSING_MILLIMAG, code).astype(np.int16)


def _from_millimag(code: np.ndarray, what: str) -> np.ndarray:
    missing = code == MISSING_MILLIMAG
    if np.any(~missing & (np.abs(code.astype(np.int32)) > MILLIMAG_LIMIT)):
        raise ValueError(f"{what}: reserved milli-magnitude value")
    return np.where(missing, np.nan, code / 1000.0)


def write_storage_catalog(
    table: StarTable,
    path: str | os.PathLike,
    colour: bool = False,
    magnitude: str = "V",
    colours: Sequence[tuple[str, str]] = (("B", "V"), ("V", "I")),
) -> None:
    """Write ``table`` as a storage catalogue (module docstring; thesis app. D).

    Args:
        table: the stars, in the order they are to be stored, positions at ``table.epoch``.
        path: the ``.cat`` file to write (replaced atomically: ``files.atomic_write``).
        colour: the colour format (Table D.2) instead of the monochrome one (Table D.1).
        magnitude: band stored in the ml/mv field.
        colours: the two colour indices (band1, band2) stored in a colour catalogue, taken from
            ``table.colour``; ignored for a monochrome one.

    Raises:
        ValueError: a value the format cannot represent (module docstring).
        KeyError: ``table`` lacks the magnitude band or a colour.
    """
    dtype = COLOUR_RECORD if colour else MONO_RECORD
    if colour and len(colours) != 2:
        raise ValueError(f"a colour storage catalogue holds 2 colours, got {len(colours)}")
    bands = [band for pair in colours for band in pair] if colour else ["", "", "", ""]
    names = [_name(table.catalog, 8, "catalogue name"), _name(magnitude, 2, "band")]
    names += [_name(band, 2, "band") for band in bands]

    ra = np.asarray(table.ra, dtype=np.float64)
    dec = np.asarray(table.dec, dtype=np.float64)
    ids = np.asarray(table.ids)
    if not np.all((ra >= 0.0) & (ra <= 2.0 * np.pi)):
        raise ValueError(f"{table.catalog}: right ascension not finite or outside [0, 2π]")
    if not np.all((dec >= -np.pi / 2) & (dec <= np.pi / 2)):
        raise ValueError(f"{table.catalog}: declination not finite or outside [−π/2, π/2]")
    if not np.all((ids >= 0) & (ids <= 0xFFFFFFFF)):
        raise ValueError(f"{table.catalog}: identifier outside 0 … 2³²−1")

    rec = np.zeros(len(table), dtype)
    for name, bit in FLAG_BITS.items():
        if name in table.flags:
            rec["flags"] |= np.where(table.flags[name], bit, 0).astype(np.uint8)
    rec["mag"] = _to_millimag(table.magnitude(magnitude), f"{magnitude} magnitude")
    rec["id"] = ids
    rec["ra"] = np.rint(ra * (SCALE / (2.0 * np.pi))).astype(np.int64) % SCALE
    rec["codec"] = np.rint((np.pi / 2 - dec) * (SCALE / np.pi)).astype(np.uint32)
    if colour:
        for field, (b1, b2) in zip(("colour1", "colour2"), colours, strict=True):
            rec[field] = _to_millimag(table.colour(b1, b2), f"{b1}-{b2} colour")
    rec["chksum"] = _record_crc8(rec.view(np.uint8).reshape(len(rec), dtype.itemsize))

    body = rec.tobytes()
    head = struct.pack(
        HEADER_FORMAT[:-1],
        MAGIC,
        VERSION,
        int(colour),
        dtype.itemsize,
        len(rec),
        zlib.crc32(body),
        float(table.epoch),
        *names,
        0,
    )
    # atomic (unique temporary file + os.replace): a kill mid-write never leaves a stub where
    # the old catalogue was
    atomic_write(path, head + struct.pack("<I", zlib.crc32(head)) + body)


def read_storage_catalog(path: str | os.PathLike) -> StarTable:
    """Read a storage catalogue into a ``StarTable`` (radians; NaN where the file has none).

    The table has the file's one magnitude band, its colours (colour format), the ``merged``
    and ``multiple`` flags, and NaN proper motions and parallax (not stored, §4.2.3.1).

    Raises:
        ValueError: a malformed, truncated or corrupted file (module docstring).
    """
    path = Path(path)
    data = path.read_bytes()
    if len(data) < HEADER_SIZE:
        raise ValueError(f"{path}: {len(data)} bytes, shorter than the {HEADER_SIZE}-byte header")
    (magic, version, fmt, size, n, body_crc, epoch, catalog, band, *rest) = struct.unpack(
        HEADER_FORMAT, data[:HEADER_SIZE]
    )
    colour_bands, reserved, head_crc = rest[:4], rest[4], rest[5]
    if magic != MAGIC:
        raise ValueError(f"{path}: not a storage catalogue (magic {magic!r})")
    if head_crc != zlib.crc32(data[: HEADER_SIZE - 4]):
        raise ValueError(f"{path}: header checksum mismatch")
    if version != VERSION or fmt not in (0, 1) or reserved != 0:
        raise ValueError(f"{path}: unsupported header (version {version}, format {fmt})")
    dtype = COLOUR_RECORD if fmt else MONO_RECORD
    if size != dtype.itemsize:
        raise ValueError(f"{path}: record size {size} for format {fmt}")
    if len(data) != HEADER_SIZE + n * size:
        raise ValueError(
            f"{path}: {len(data)} bytes, expected {HEADER_SIZE + n * size} for "
            f"{n} records (truncated or trailing bytes)"
        )
    body = data[HEADER_SIZE:]
    raw = np.frombuffer(body, np.uint8).reshape(n, size)
    rec = np.frombuffer(body, dtype)
    bad = np.flatnonzero(_record_crc8(raw) != rec["chksum"])
    if bad.size:
        raise ValueError(f"{path}: record {bad[0]} checksum mismatch ({bad.size} records)")
    if zlib.crc32(body) != body_crc:
        raise ValueError(f"{path}: record data checksum mismatch")
    if np.any(rec["flags"] & _RESERVED_FLAGS):
        raise ValueError(f"{path}: reserved flag bits set")
    if np.any(rec["ra"] >= SCALE) or np.any(rec["codec"] > SCALE):
        raise ValueError(f"{path}: reserved right ascension or co-declination value")

    catalog, band = _unname(catalog, "catalogue"), _unname(band, "band")
    names = [_unname(b, "colour band") for b in colour_bands]
    if not band or (not all(names) if fmt else any(names)):
        raise ValueError(f"{path}: band names {band!r}, {names} do not fit format {fmt}")
    pairs = [(names[0], names[1]), (names[2], names[3])] if fmt else []
    colours = {
        pair: _from_millimag(rec[field], f"{path}: {pair[0]}-{pair[1]}")
        for pair, field in zip(pairs, ("colour1", "colour2"))
    }
    nan = np.full(n, np.nan)
    return StarTable(
        catalog=catalog,
        ids=rec["id"].astype(np.int64),
        ra=rec["ra"] * RA_QUANTUM,
        dec=np.pi / 2 - rec["codec"] * CODEC_QUANTUM,
        epoch=epoch,
        pm_ra=nan,
        pm_dec=nan.copy(),
        parallax=nan.copy(),
        magnitudes={band: _from_millimag(rec["mag"], f"{path}: {band}")},
        colours=colours,
        flags={name: (rec["flags"] & bit) != 0 for name, bit in FLAG_BITS.items()},
    )


@dataclass(frozen=True)
class WorkingCatalog:
    """The in-memory catalogue the star identifier uses (§4.2.3.2), float64 throughout.

    Attributes:
        catalog: source catalogue name.
        epoch: Julian epoch of the positions [yr].
        ids: identifiers, int64, shape ``(n,)``.
        vectors: ICRS unit vectors (Eq. 4.4–4.6), shape ``(n, 3)``.
        band: the magnitude band.
        magnitudes: magnitudes in ``band`` [mag], shape ``(n,)``, NaN: none.
        colour_bands: (band1, band2) of each colour column.
        colours: colour indices [mag], shape ``(n, len(colour_bands))``, NaN: none.
    """

    catalog: str
    epoch: float
    ids: np.ndarray
    vectors: np.ndarray
    band: str
    magnitudes: np.ndarray
    colour_bands: tuple[tuple[str, str], ...]
    colours: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.ids)
        shapes = {"vectors": (n, 3), "magnitudes": (n,), "colours": (n, len(self.colour_bands))}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"{name} has shape {np.shape(getattr(self, name))}, expected {shape}"
                )

    def __len__(self) -> int:
        return len(self.ids)


def working_catalog(
    table_or_storage: StarTable | str | os.PathLike,
    magnitude: str | None = None,
    colours: Sequence[tuple[str, str]] | None = None,
) -> WorkingCatalog:
    """The working catalogue of a ``StarTable`` or of a storage catalogue file, in its order.

    Args:
        table_or_storage: a table, or the path of a storage catalogue (read with
            ``read_storage_catalog``).
        magnitude: the band; default: the table's only band if it has one (as a storage
            catalogue has), else "V".
        colours: (band1, band2) colours to keep; default: all the table's catalogued colours.

    Raises:
        KeyError: the table lacks the band or a colour.
    """
    table = table_or_storage
    if not isinstance(table, StarTable):
        table = read_storage_catalog(table)
    if magnitude is None:
        magnitude = next(iter(table.magnitudes)) if len(table.magnitudes) == 1 else "V"
    pairs = tuple(table.colours) if colours is None else tuple(tuple(p) for p in colours)
    n = len(table)
    return WorkingCatalog(
        catalog=table.catalog,
        epoch=float(table.epoch),
        ids=np.asarray(table.ids, dtype=np.int64),
        vectors=table.unit_vectors(),
        band=magnitude,
        magnitudes=np.asarray(table.magnitude(magnitude), dtype=np.float64),
        colour_bands=pairs,
        colours=np.stack([table.colour(*p) for p in pairs], axis=1).astype(np.float64)
        if pairs
        else np.empty((n, 0)),
    )
