"""The readers that decode only what the Tracks need (issue 23) give the Tracks the message-by-message
readers give, byte for byte: every sample format (logs/*.tlog, logs/*.bin, .ulg logs written here, and
../shared/reallogs and ../shared/ulogs when present), damaged variants of the samples, and the
vectorised MAVLink checksum against pymavlink's own.

The references: ``read_tlog_decoded`` (pymavlink's ``recv_msg`` for every message),
``read_dataflash_decoded`` (DFReader's ``recv_match`` making a DFMessage of every kept record) and,
for ULog, pyulog parsing every topic of the file (no ``message_name_filter_list``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavclass.bench.hostile_inputs import corrupt_log
from mavclass.telemetry.dataflash import read_dataflash, read_dataflash_decoded
from mavclass.telemetry.errors import TelemetryFileError
from mavclass.telemetry.tlog_frames import x25_crc
from mavclass.telemetry.tlog_reader import read_tlog, read_tlog_decoded
from mavclass.telemetry.ulog import read_ulog

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "logs"
SHARED = ROOT.parent / "shared"


def _files(folder: Path, *suffixes: str) -> list[Path]:
    return sorted(p for p in folder.glob("*") if p.suffix.lower() in suffixes) if folder.is_dir() else []


TLOGS = _files(LOGS, ".tlog") + _files(SHARED / "reallogs", ".tlog")
BINS = _files(LOGS, ".bin") + _files(SHARED / "reallogs", ".bin")
ULOGS = _files(SHARED / "reallogs", ".ulg") + _files(SHARED / "ulogs", ".ulg")


def digest(tracks: dict) -> list:
    """Everything a Track holds, comparable with ==: both streams (times, values, segments, counts of
    samples offered, stored and dropped by reason), the status series, what the vehicle declares,
    its parameters, message counts (in order), position source, times seen and whether the file was cut."""
    out = []
    for key, tr in tracks.items():
        d: dict = {"key": key}
        for name in ("position", "attitude"):
            s = getattr(tr, name)
            d[name] = (s.time_ms.tobytes(), s.values.tobytes(), s.segment.tobytes(), s.received, s.accepted,
                       sorted(s.dropped.items()))
        d["status"] = [(f, *(a.tobytes() for a in tr.status.changes(f))) for f in tr.status.fields()]
        for a in ("mav_type", "autopilot", "declared", "declared_class", "position_source", "first_seen",
                  "last_seen", "source"):
            d[a] = getattr(tr, a)
        d["parameters"] = sorted(tr.parameters.items())
        d["message_counts"] = list(tr.message_counts.items())
        d["truncated"] = getattr(tr, "truncated", None)
        out.append(d)
    return out


def assert_same(got: dict, want: dict, what: object) -> None:
    a, b = digest(got), digest(want)
    assert [d["key"] for d in a] == [d["key"] for d in b], what
    for x, y in zip(a, b, strict=True):
        for field in x:
            assert x[field] == y[field], (what, x["key"], field)


def _outcome(read, path: Path) -> tuple:
    stats: dict = {}
    try:
        tracks = read(path, stats=stats)
    except TelemetryFileError as exc:
        return "error", str(exc), None, None
    reader = stats.pop("reader")
    return "tracks", stats, tracks, reader


def _ids(paths: list[Path]) -> list[str]:
    return [p.name[-60:] for p in paths]


def _indexed_equals_decoded(indexed, decoded, path: Path) -> None:
    new_stats: dict = {}
    new = indexed(path, stats=new_stats)
    old_stats: dict = {}
    old = decoded(path, stats=old_stats)
    assert new_stats.pop("reader") == "indexed" and old_stats.pop("reader") == "decoded"
    assert new_stats == old_stats
    assert_same(new, old, path)


@pytest.mark.parametrize("path", TLOGS, ids=_ids(TLOGS))
def test_tlog_indexed_equals_decoded(path: Path) -> None:
    _indexed_equals_decoded(read_tlog, read_tlog_decoded, path)


@pytest.mark.parametrize("path", BINS, ids=_ids(BINS))
def test_dataflash_indexed_equals_decoded(path: Path) -> None:
    _indexed_equals_decoded(read_dataflash, read_dataflash_decoded, path)


class _CutWatch:
    """The file handle the reference parser reads through, noting whether the file ends inside a message
    (the bounded parser's former way): pyulog stops quietly at a short read, and the only clean end is
    an empty read where a message header would start."""

    def __init__(self, handle) -> None:
        self._handle = handle
        self.cut = False

    def read(self, size: int = -1) -> bytes:
        data = self._handle.read(size)
        if size is not None and size > 0 and len(data) < size:
            self.cut = not (size == 3 and not data)  # 3: a message header (uint16 size, uint8 type)
        return data

    def __getattr__(self, name: str):
        return getattr(self._handle, name)


def _full_decode_open(path: str, capacity: int):
    """The ULog reference: pyulog parsing every topic and instance (no filter list, no caps), with what
    the bounded parser reports besides (data messages, per-topic counts of instance 0, the cut)."""
    from pyulog import ULog

    with open(path, "rb") as f:
        watch = _CutWatch(f)
        log = ULog(watch)
    log.cut = watch.cut
    log.n_data = sum(len(d.data["timestamp"]) for d in log.data_list)
    log.capped = set()
    log.per_topic = {}
    for d in log.data_list:
        if d.multi_id == 0:
            log.per_topic[d.name] = log.per_topic.get(d.name, 0) + len(d.data["timestamp"])
    return log


def _synthetic_ulogs(tmp_path: Path) -> list[Path]:
    from test_ulog import write_log

    out = []
    for name, kw in (("plain", {}), ("vtol", {"vtol": True}), ("old", {"old_layout": True}),
                     ("norates", {"rates": False}), ("global", {"local": False})):
        p = tmp_path / f"{name}.ulg"
        write_log(p, **kw)
        out.append(p)
    data = out[0].read_bytes()
    for share in (0.5, 0.77, 0.999):  # cut inside a message: the truncation flag must agree too
        p = tmp_path / f"cut{share}.ulg"
        p.write_bytes(data[: int(share * len(data))])
        out.append(p)
    return out


def test_ulog_filtered_equals_full_decode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mavclass.telemetry.ulog as ulog

    paths = _synthetic_ulogs(tmp_path) + ULOGS
    filtered = {p: read_ulog(p) for p in paths}
    for p in paths:
        assert all(t.truncated == p.name.startswith("cut") for t in filtered[p].values()) or p in ULOGS, p
    monkeypatch.setattr(ulog, "_open", _full_decode_open)
    for p in paths:
        assert_same(filtered[p], read_ulog(p), p)


@pytest.mark.parametrize("suffix", [".tlog", ".bin"])
def test_damaged_logs_read_alike(tmp_path: Path, suffix: str) -> None:
    """Seeded damage of every kind (cuts, bit flips, overwritten and repeated stretches, huge stamps...):
    the same Tracks, statistics and errors from both readers; the indexed one keeps its path where it
    can (the tlog walk hands damaged stretches to pymavlink and takes over again)."""
    new, old = (read_tlog, read_tlog_decoded) if suffix == ".tlog" else (read_dataflash, read_dataflash_decoded)
    samples = [p.read_bytes() for p in sorted(LOGS.glob(f"*{suffix}"))]
    if not samples:
        pytest.skip("sample logs not generated")
    rng = np.random.default_rng(23)
    indexed = 0
    for i in range(60):
        kind, data = corrupt_log(samples[i % len(samples)], rng)
        path = tmp_path / f"damaged{i}{suffix}"
        path.write_bytes(data)
        a, b = _outcome(new, path), _outcome(old, path)
        assert a[0] == b[0], (i, kind, a[:2], b[:2])
        if a[0] == "error":
            assert a[1] == b[1], (i, kind)
            continue
        assert a[1] == b[1], (i, kind)
        assert_same(a[2], b[2], (i, kind))
        indexed += a[3] == "indexed"
    assert indexed >= 20


def test_x25_crc_is_pymavlinks() -> None:
    from pymavlink.dialects.v20 import common as mavlink2

    rng = np.random.default_rng(1)
    for width in (0, 1, 5, 37, 254):
        rows = rng.integers(0, 256, (50, width), dtype=np.uint8)
        extra = rng.integers(0, 256, 50, dtype=np.uint8)
        got = x25_crc(rows, extra)
        want = [mavlink2.x25crc(bytes(r) + bytes([e])).crc for r, e in zip(rows, extra, strict=True)]
        assert got.tolist() == want, width


def test_nan_aware_max_is_pythons() -> None:
    """XKF4's test ratio is ``max(SV, SP, SH)`` in the decoding reader, with Python's NaN rule."""
    from mavclass.telemetry.dataflash_index import _python_max

    values = [float("nan"), 0.5, 2.0, -1.0]
    combos = [(a, b, c) for a in values for b in values for c in values]
    got = _python_max(*(np.array(col) for col in zip(*combos, strict=True)))
    want = [max(a, b, c) for a, b, c in combos]
    assert np.array_equal(got, np.array(want), equal_nan=True)
