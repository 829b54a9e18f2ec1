"""Storage catalogue (thesis app. D, Tables D.1–D.2) and working catalogue (§4.2.3.2)."""

from __future__ import annotations

import struct
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from startrack_jax.catalog import load_hipparcos2
from startrack_jax.catalog.storage import (
    CODEC_QUANTUM,
    COLOUR_RECORD,
    HEADER_FORMAT,
    HEADER_SIZE,
    MISSING_MILLIMAG,
    MONO_RECORD,
    RA_QUANTUM,
    SCALE,
    WorkingCatalog,
    crc8,
    read_storage_catalog,
    working_catalog,
    write_storage_catalog,
)
from startrack_jax.catalog.table import StarTable

COLOURS = (("B", "V"), ("V", "I"))


def _table(n: int = 200, seed: int = 1) -> StarTable:
    """``n`` ≥ 6 random stars, the first 6 edge cases: RA 0 and 360°, poles, ±30 mag, NaN B−V."""
    rng = np.random.default_rng(seed)
    ra = rng.uniform(0.0, 2 * np.pi, n)
    dec = np.arcsin(rng.uniform(-1.0, 1.0, n))
    ra[:4] = [0.0, 2 * np.pi - 1e-12, 1.0, 2 * np.pi]
    dec[:4] = [np.pi / 2, -np.pi / 2, 0.0, 0.3]
    v = rng.uniform(-1.5, 12.0, n)
    v[:2] = [-30.0, 30.0]
    b_v, v_i = rng.uniform(-0.4, 2.5, n), rng.uniform(-0.5, 4.0, n)
    b_v[5] = np.nan
    nan = np.full(n, np.nan)
    return StarTable(
        catalog="hip2",
        ids=rng.integers(0, 2**32, n),
        ra=ra,
        dec=dec,
        epoch=2020.0,
        pm_ra=nan,
        pm_dec=nan,
        parallax=nan,
        magnitudes={"V": v},
        colours={("B", "V"): b_v, ("V", "I"): v_i},
        flags={"merged": rng.random(n) < 0.3, "multiple": rng.random(n) < 0.3},
    )


def _write(table: StarTable, path: Path, colour: bool) -> bytes:
    write_storage_catalog(table, path, colour=colour, magnitude="V", colours=COLOURS)
    return path.read_bytes()


def _reseal(data: bytes) -> bytes:
    """Recompute every checksum of a (deliberately altered) storage catalogue."""
    head = bytearray(data[:HEADER_SIZE])
    size, n = struct.unpack_from("<HI", head, 6)
    raw = np.frombuffer(data[HEADER_SIZE:], np.uint8).reshape(n, size).copy()
    raw[:, 1] = crc8(np.delete(raw, 1, axis=1))
    body = raw.tobytes()
    struct.pack_into("<I", head, 12, zlib.crc32(body))
    struct.pack_into("<I", head, 44, zlib.crc32(bytes(head[:44])))
    return bytes(head) + body


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.remainder(a - b + np.pi, 2 * np.pi) - np.pi)


# ---------------------------------------------------------------------------------------------
# layout


def test_sizes() -> None:
    assert HEADER_SIZE == struct.calcsize(HEADER_FORMAT) == 48
    assert MONO_RECORD.itemsize == 16 and COLOUR_RECORD.itemsize == 20


@pytest.mark.parametrize("colour, size", [(False, 16), (True, 20)])
def test_file_size(tmp_path: Path, colour: bool, size: int) -> None:
    table = _table(37)
    assert len(_write(table, tmp_path / "s.cat", colour)) == 48 + 37 * size


def test_crc8_check_value() -> None:
    # CRC-8/SMBUS check value (reveng catalogue): "123456789" -> 0xF4
    assert crc8(np.frombuffer(b"123456789", np.uint8)[None, :])[0] == 0xF4


def test_bytes_follow_tables_d1_d2(tmp_path: Path) -> None:
    one = StarTable(
        catalog="hip2",
        ids=np.array([12345]),
        ra=np.array([np.pi]),
        dec=np.array([0.0]),
        epoch=1991.25,
        pm_ra=np.full(1, np.nan),
        pm_dec=np.full(1, np.nan),
        parallax=np.full(1, np.nan),
        magnitudes={"V": np.array([1.234])},
        colours={("B", "V"): np.array([-0.5]), ("V", "I"): np.array([1.0])},
        flags={"merged": np.array([True]), "multiple": np.array([False])},
    )
    data = _write(one, tmp_path / "c.cat", colour=True)
    head, rec = data[:48], data[48:]
    # flags, chksum, mv=1234, ID=12345, RA=180° -> 3C000000h, dec 0° -> co-dec 90°, B-V, V-I
    body = b"\x01" + b"\xd2\x04" + b"\x39\x30\x00\x00" + b"\x00\x00\x00\x3c" * 2
    assert rec[:1] + rec[2:16] == body
    assert rec[16:] == struct.pack("<hh", -500, 1000)
    assert rec[1] == crc8(np.frombuffer(body + rec[16:], np.uint8)[None, :])[0]
    assert head[:8] == b"SCAT\x01\x01\x14\x00" and head[8:12] == struct.pack("<I", 1)
    assert head[12:16] == struct.pack("<I", zlib.crc32(rec))
    assert head[16:24] == struct.pack("<d", 1991.25)
    assert head[24:44] == b"hip2\0\0\0\0" + b"V\0" + b"B\0V\0V\0I\0" + b"\0\0"
    assert head[44:] == struct.pack("<I", zlib.crc32(head[:44]))
    mono = _write(one, tmp_path / "m.cat", colour=False)
    assert mono[4:8] == b"\x01\x00\x10\x00" and mono[34:42] == bytes(8)
    assert mono[48:49] + mono[50:] == body


def test_poles_and_ra_wrap(tmp_path: Path) -> None:
    data = _write(_table(), tmp_path / "s.cat", colour=False)
    rec = np.frombuffer(data[48:], MONO_RECORD)
    assert list(rec["codec"][:2]) == [0, SCALE]  # δ = +90°, −90°
    assert rec["ra"][0] == 0 and rec["ra"][1] == 0 and rec["ra"][3] == 0  # 360° stored as 0


# ---------------------------------------------------------------------------------------------
# round trip


@pytest.mark.parametrize("colour", [False, True])
def test_round_trip_byte_exact(tmp_path: Path, colour: bool) -> None:
    table = _table()
    first = _write(table, tmp_path / "a.cat", colour)
    back = read_storage_catalog(tmp_path / "a.cat")
    assert _write(back, tmp_path / "b.cat", colour) == first
    assert back.catalog == "hip2" and back.epoch == 2020.0 and len(back) == len(table)
    np.testing.assert_array_equal(back.ids, table.ids)
    assert np.all(_angle_diff(back.ra, table.ra) <= RA_QUANTUM / 2 + 1e-14)
    assert np.all(np.abs(back.dec - table.dec) <= CODEC_QUANTUM / 2 + 1e-14)
    assert np.all(np.abs(back.magnitude("V") - table.magnitude("V")) <= 0.0005 + 1e-12)
    for name in ("merged", "multiple"):
        np.testing.assert_array_equal(back.flags[name], table.flags[name])
    assert np.all(np.isnan(back.pm_ra) & np.isnan(back.parallax))
    if colour:
        assert list(back.colours) == list(COLOURS)
        for pair in COLOURS:
            np.testing.assert_allclose(
                back.colour(*pair), table.colour(*pair), rtol=0, atol=0.0005 + 1e-12
            )
    else:
        assert back.colours == {}


def test_nan_colour_and_magnitude_use_reserved_value(tmp_path: Path) -> None:
    table = _table()
    table.magnitudes["V"][7] = np.nan
    data = _write(table, tmp_path / "s.cat", colour=True)
    rec = np.frombuffer(data[48:], COLOUR_RECORD)
    assert rec["colour1"][5] == MISSING_MILLIMAG and rec["mag"][7] == MISSING_MILLIMAG
    back = read_storage_catalog(tmp_path / "s.cat")
    assert np.isnan(back.colour("B", "V")[5]) and np.isnan(back.magnitude("V")[7])
    assert np.count_nonzero(np.isnan(back.colour("B", "V"))) == 1
    wc = working_catalog(tmp_path / "s.cat")
    assert np.isnan(wc.colours[5, 0]) and not np.isnan(wc.colours[5, 1])


# ---------------------------------------------------------------------------------------------
# errors


def test_every_flipped_byte_is_detected(tmp_path: Path) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=True)
    bad = tmp_path / "bad.cat"
    for i in range(len(data)):
        for mask in (0x01, 0x80, 0xFF):  # lowest bit, highest bit, whole byte
            bad.write_bytes(data[:i] + bytes([data[i] ^ mask]) + data[i + 1 :])
            with pytest.raises(ValueError):
                read_storage_catalog(bad)


def test_swapped_records_are_detected(tmp_path: Path) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=False)
    swapped = data[:48] + data[64:80] + data[48:64] + data[80:]
    (tmp_path / "bad.cat").write_bytes(swapped)
    with pytest.raises(ValueError, match="data checksum"):
        read_storage_catalog(tmp_path / "bad.cat")


@pytest.mark.parametrize("cut", [slice(0, 0), slice(0, 47), slice(0, 48 + 16), slice(0, -1)])
def test_truncated_file(tmp_path: Path, cut: slice) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=False)
    (tmp_path / "t.cat").write_bytes(data[cut])
    with pytest.raises(ValueError):
        read_storage_catalog(tmp_path / "t.cat")


def test_trailing_bytes(tmp_path: Path) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=False)
    (tmp_path / "t.cat").write_bytes(data + b"\0")
    with pytest.raises(ValueError, match="trailing"):
        read_storage_catalog(tmp_path / "t.cat")


@pytest.mark.parametrize(
    "offset, value, match",
    [
        (0, b"SCAU", "magic"),
        (4, b"\x02", "unsupported"),
        (5, b"\x02", "unsupported"),
        (5, b"\x01", "record size"),
        (42, b"\x01", "unsupported"),
        (32, b"\0", "band"),
        (34, b"B", "band"),
        (24, b"\xff", "ASCII"),
    ],
)
def test_bad_header(tmp_path: Path, offset: int, value: bytes, match: str) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=False)
    patched = data[:offset] + value + data[offset + len(value) :]
    (tmp_path / "h.cat").write_bytes(_reseal(patched))
    with pytest.raises(ValueError, match=match):
        read_storage_catalog(tmp_path / "h.cat")


@pytest.mark.parametrize(
    "offset, value, match",
    [
        (0, struct.pack("<B", 0x04), "flag"),
        (2, struct.pack("<h", 30001), "reserved"),
        (2, struct.pack("<h", -30001), "reserved"),
        (8, struct.pack("<I", SCALE), "reserved"),
        (12, struct.pack("<I", SCALE + 1), "reserved"),
        (16, struct.pack("<h", -32767), "reserved"),
    ],
)
def test_reserved_record_values(tmp_path: Path, offset: int, value: bytes, match: str) -> None:
    data = _write(_table(8), tmp_path / "s.cat", colour=True)
    read_storage_catalog(tmp_path / "s.cat")
    (tmp_path / "ok.cat").write_bytes(_reseal(data))
    read_storage_catalog(tmp_path / "ok.cat")  # _reseal alone changes nothing
    at = 48 + 20 + offset  # second record
    (tmp_path / "r.cat").write_bytes(_reseal(data[:at] + value + data[at + len(value) :]))
    with pytest.raises(ValueError, match=match):
        read_storage_catalog(tmp_path / "r.cat")


def _altered(**changes) -> StarTable:
    table = _table(10)
    columns = {
        "ra": table.ra.copy(),
        "dec": table.dec.copy(),
        "ids": table.ids.copy(),
        "V": table.magnitude("V").copy(),
        "B-V": table.colour("B", "V").copy(),
    }
    for name, value in changes.items():
        columns[name.replace("_", "-")][3] = value
    return StarTable(
        catalog=table.catalog,
        ids=columns["ids"],
        ra=columns["ra"],
        dec=columns["dec"],
        epoch=table.epoch,
        pm_ra=table.pm_ra,
        pm_dec=table.pm_dec,
        parallax=table.parallax,
        magnitudes={"V": columns["V"]},
        colours={("B", "V"): columns["B-V"], ("V", "I"): table.colour("V", "I")},
        flags=table.flags,
    )


@pytest.mark.parametrize(
    "changes",
    [
        {"V": 30.001},
        {"V": -31.0},
        {"V": np.inf},
        {"B_V": 40.0},
        {"ra": -1e-9},
        {"ra": 7.0},
        {"ra": np.nan},
        {"dec": 1.6},
        {"dec": np.nan},
        {"ids": -1},
        {"ids": 2**32},
    ],
)
def test_unrepresentable_values_raise_on_write(tmp_path: Path, changes: dict) -> None:
    with pytest.raises(ValueError):
        write_storage_catalog(_altered(**changes), tmp_path / "s.cat", colour=True)


def test_bad_arguments_raise_on_write(tmp_path: Path) -> None:
    table = _table(8)
    with pytest.raises(ValueError, match="2 colours"):
        write_storage_catalog(table, tmp_path / "s.cat", colour=True, colours=(("B", "V"),))
    with pytest.raises(ValueError, match="fit"):
        write_storage_catalog(
            table, tmp_path / "s.cat", colours=(("B", "V"), ("V", "I_c")), colour=True
        )
    with pytest.raises(KeyError):
        write_storage_catalog(table, tmp_path / "s.cat", magnitude="Hp")


def test_edge_magnitudes_are_representable(tmp_path: Path) -> None:
    table = _altered(V=-30.0004)
    write_storage_catalog(table, tmp_path / "s.cat")
    assert read_storage_catalog(tmp_path / "s.cat").magnitude("V")[3] == -30.0


# ---------------------------------------------------------------------------------------------
# working catalogue


def test_working_catalog_unit_vectors(tmp_path: Path) -> None:
    from astropy import units as u
    from astropy.coordinates import SkyCoord

    _write(_table(2000), tmp_path / "s.cat", colour=True)
    wc = working_catalog(tmp_path / "s.cat")
    assert isinstance(wc, WorkingCatalog) and len(wc) == 2000
    assert wc.vectors.dtype == np.float64 and wc.vectors.shape == (2000, 3)
    assert np.max(np.abs(np.linalg.norm(wc.vectors, axis=1) - 1.0)) <= 1e-15
    back = read_storage_catalog(tmp_path / "s.cat")
    sky = SkyCoord(ra=back.ra * u.rad, dec=back.dec * u.rad, frame="icrs")
    np.testing.assert_allclose(wc.vectors, sky.cartesian.xyz.value.T, rtol=0, atol=1e-12)
    assert wc.band == "V" and wc.colour_bands == COLOURS and wc.colours.shape == (2000, 2)
    np.testing.assert_array_equal(wc.magnitudes, back.magnitude("V"))
    np.testing.assert_array_equal(wc.ids, back.ids)


def test_working_catalog_of_monochrome_file_and_table(tmp_path: Path) -> None:
    table = _table()
    _write(table, tmp_path / "m.cat", colour=False)
    wc = working_catalog(tmp_path / "m.cat")
    assert wc.colour_bands == () and wc.colours.shape == (len(table), 0)
    direct = working_catalog(table, colours=[("V", "I")])
    assert direct.band == "V" and direct.colour_bands == (("V", "I"),)
    np.testing.assert_array_equal(direct.colours[:, 0], table.colour("V", "I"))
    sin = np.linalg.norm(np.cross(wc.vectors, direct.vectors), axis=1)
    angle = np.arctan2(sin, np.sum(wc.vectors * direct.vectors, axis=1))
    assert np.max(angle) < RA_QUANTUM  # within the quantisation
    with pytest.raises(ValueError, match="shape"):
        WorkingCatalog(
            "x", 2000.0, np.arange(2), np.zeros((2, 2)), "V", np.zeros(2), (), np.zeros((2, 0))
        )


# ---------------------------------------------------------------------------------------------
# Hipparcos-2


@pytest.fixture(scope="module")
def hip2_bright() -> StarTable:
    hip = load_hipparcos2()
    return hip.select(np.argsort(hip.magnitude("V"), kind="stable")[:5000])


@pytest.mark.parametrize("colour", [False, True])
def test_hipparcos2_round_trip(tmp_path: Path, hip2_bright: StarTable, colour: bool) -> None:
    start = time.perf_counter()
    write_storage_catalog(hip2_bright, tmp_path / "a.cat", colour=colour)
    back = read_storage_catalog(tmp_path / "a.cat")
    write_storage_catalog(back, tmp_path / "b.cat", colour=colour)
    wc = working_catalog(tmp_path / "b.cat")
    elapsed = time.perf_counter() - start
    assert elapsed < 2.0, elapsed
    assert (tmp_path / "a.cat").read_bytes() == (tmp_path / "b.cat").read_bytes()
    assert len(wc) == 5000 and wc.catalog == "hip2" and wc.epoch == 1991.25
    np.testing.assert_array_equal(back.ids, hip2_bright.ids)
    assert np.all(_angle_diff(back.ra, hip2_bright.ra) <= RA_QUANTUM / 2 + 1e-14)
    assert np.all(np.abs(back.dec - hip2_bright.dec) <= CODEC_QUANTUM / 2 + 1e-14)
    assert np.all(np.abs(wc.magnitudes - hip2_bright.magnitude("V")) <= 0.0005 + 1e-12)
    np.testing.assert_array_equal(back.flags["multiple"], hip2_bright.flags["multiple"])
    assert not np.any(back.flags["merged"])


def test_overwrite_is_atomic(tmp_path: Path, monkeypatch) -> None:
    """A write killed after part of the data (here: fsync fails) leaves the old catalogue
    whole and no temporary file behind; a planted symlink is replaced, not followed."""
    import startrack_jax.files as files

    path = tmp_path / "stars.cat"
    old = _write(_table(50), path, False)

    def dies(fd):
        raise OSError("disk gone")

    monkeypatch.setattr(files.os, "fsync", dies)
    with pytest.raises(OSError, match="disk gone"):
        write_storage_catalog(_table(80, seed=2), path)
    monkeypatch.undo()
    assert path.read_bytes() == old and sorted(p.name for p in tmp_path.iterdir()) == ["stars.cat"]
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    link = tmp_path / "link.cat"
    link.symlink_to(victim)
    write_storage_catalog(_table(10), link)
    assert victim.read_bytes() == b"keep" and len(read_storage_catalog(link)) == 10
