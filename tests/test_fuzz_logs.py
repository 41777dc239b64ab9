"""Fuzzing the file-to-Track path (hypothesis, bounded): damaged logs read what they can or raise
TelemetryFileError with a one-line reason naming the file; no other exception, no unbounded memory; and
``mavclass label`` reports each damaged file on its row without a traceback."""

from __future__ import annotations

import json
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavclass.bench.fuzz_bench import PNG_HEAD, corrupt_log, read_outcome, sample_logs
from mavclass.telemetry.tlog import TelemetryFileError, read_log

LOGS = sample_logs()
BLOBS = {p.name: p.read_bytes() for p in LOGS}


def outcome_of(tmp_path: Path, name: str, data: bytes) -> tuple[str, str]:
    path = tmp_path / name
    path.write_bytes(data)
    kind, text = read_outcome(path)
    assert kind != "crash", (name, len(data), text)
    if kind == "error":
        assert str(path) in text and "\n" not in text  # names the file, one line
    return kind, text


def test_sample_logs_present_and_readable() -> None:
    assert {p.suffix for p in LOGS} == {".tlog", ".bin"} and len(LOGS) >= 6
    for p in LOGS:
        tracks = read_log(p)
        assert any(len(t.position) and len(t.attitude) for t in tracks.values()), p


# Fixed-seed samples instead of hypothesis draws over whole logs: each read of a sample log costs up to
# a second (DFReader), so every log gets a few seeded cuts / flip sets and every corruption kind is
# applied to two logs, rather than 120 random draws per test that covered the same logs unevenly.
CORRUPTION_KINDS = ("empty", "truncate", "bitflip", "overwrite", "png", "huge_timestamp", "zero_message",
                    "duplicate_chunk", "zeros", "head_only", "random")


@pytest.mark.parametrize("name", sorted(BLOBS))
def test_truncated_at_any_byte(tmp_path: Path, name: str) -> None:
    data = BLOBS[name]
    rng = np.random.default_rng(sorted(BLOBS).index(name))
    cuts = [rng.uniform(0.0, 0.6), rng.uniform(0.6, 0.95), rng.uniform(0.95, 1.0)]  # early, late, near the end
    for cut in cuts:
        n = int(cut * len(data))
        kind, _ = outcome_of(tmp_path, name, data[:n])
        if n >= 0.6 * len(data):  # most of the log is there: it is read, up to the damage
            assert kind == "tracks", (name, n)


@pytest.mark.parametrize("name", sorted(BLOBS))
def test_bit_flipped(tmp_path: Path, name: str) -> None:
    rng = np.random.default_rng(100 + sorted(BLOBS).index(name))
    for n_flips in (1, int(rng.integers(2, 33))):  # one flip, and a burst of up to 32 with one bit
        b = bytearray(BLOBS[name])
        bit = int(rng.integers(8))
        for i in rng.integers(0, len(b), n_flips):
            b[int(i)] ^= 1 << bit
        outcome_of(tmp_path, name, bytes(b))


def test_corruption_kinds_listed_here_are_all_of_them() -> None:
    """The kinds corrupt_log draws from are exactly CORRUPTION_KINDS (a new kind gets covered below)."""
    rng = np.random.default_rng(0)
    drawn = {corrupt_log(b"\xfe" * 64, rng)[0] for _ in range(600)}
    assert drawn == set(CORRUPTION_KINDS)


@pytest.mark.parametrize("k", range(len(CORRUPTION_KINDS)), ids=CORRUPTION_KINDS)
def test_corruptions_of_every_kind(tmp_path: Path, k: int) -> None:
    names = sorted(BLOBS)
    for j, name in enumerate((names[k % len(names)], names[(k + len(names) // 2) % len(names)])):
        kind, data = corrupt_log(BLOBS[name], np.random.default_rng(1000 * k + j), CORRUPTION_KINDS[k])
        assert kind == CORRUPTION_KINDS[k]
        outcome_of(tmp_path, name, data)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=3000), suffix=st.sampled_from([".tlog", ".bin", ".log"]))
def test_random_bytes(tmp_path: Path, data: bytes, suffix: str) -> None:
    outcome_of(tmp_path, "random" + suffix, data)


@pytest.mark.parametrize("suffix", [".tlog", ".bin"])
def test_wrong_format_empty_and_zero_message(tmp_path: Path, suffix: str) -> None:
    for name, data, words in (
        ("png", PNG_HEAD + b"\x00" * 500, "PNG image"),
        ("empty", b"", "empty file"),
        ("zeros", b"\x00" * 4096, ""),
        ("stamps", struct.pack(">Q", 1_765_000_000_000_000) * 20, ""),  # record stamps, no packets
    ):
        kind, text = outcome_of(tmp_path, name + suffix, data)
        assert kind == "error" and words in text, (name, text)
    with pytest.raises(TelemetryFileError, match="no such file"):
        read_log(tmp_path / "missing.tlog")
    (tmp_path / "folder.tlog").mkdir(exist_ok=True)
    with pytest.raises(TelemetryFileError, match="not a regular file"):
        read_log(tmp_path / "folder.tlog")


def test_huge_timestamps(tmp_path: Path) -> None:
    """Far-future record stamps (wall times) still read; far-future time_boot_ms values are dropped by reason."""
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as mavlink2

    src_path = LOGS[[p.name for p in LOGS].index("quadcopter.tlog")]
    good = read_log(src_path)
    src = mavutil.mavlink_connection(str(src_path))
    out = bytearray()
    while True:
        m = src.recv_msg()
        if m is None:
            break
        out += b"\xff" * 8 + m.get_msgbuf()  # every record stamp set to the largest value
    kind, _ = outcome_of(tmp_path, "future.tlog", bytes(out))
    assert kind == "tracks"
    assert len(read_log(tmp_path / "future.tlog")[(1, 1)].position) == len(good[(1, 1)].position)

    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    rec = bytearray()
    for k in range(50):  # time_boot_ms at the top of the uint32 range, then wrapping to 0
        t = (2**32 - 1 - 25 * 40 + 40 * k) % 2**32
        rec += struct.pack(">Q", 1_765_000_000_000_000 + k) + mav.attitude_encode(t, 0, 0, 0, 0, 0, 0).pack(mav)
    kind, _ = outcome_of(tmp_path, "wrap.tlog", bytes(rec))
    assert kind == "tracks"


def test_generated_small_logs_truncated_everywhere(tmp_path: Path) -> None:
    """Small simulator logs (tlog and every DataFlash variant) cut at a sweep of byte offsets."""
    from sim.mavlink.dataflash_writer import VARIANTS, write_dataflash
    from sim.mavlink.encoder import encode_stream
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.tlog_writer import write_tlog

    flown = fly_fleet([("quadcopter", 1)], duration=3.0, seed=7)
    write_tlog(tmp_path / "small.tlog", encode_stream([flown[0].vehicle]), start_unix=1.7e9)
    files = [tmp_path / "small.tlog"]
    for variant in VARIANTS:
        p = tmp_path / f"small-{variant}.bin"
        write_dataflash(p, flown[0].time, flown[0].states, "quadcopter", variant)
        files.append(p)
    for k, p in enumerate(files):
        data = p.read_bytes()
        cuts = np.random.default_rng(k).integers(0, len(data), 10)  # seeded offsets, plus both ends
        for n in np.unique(np.concatenate([[0, 1, len(data) - 1], cuts])):
            outcome_of(tmp_path, "cut" + p.suffix, data[:n])


def test_memory_bounded_on_hostile_file(tmp_path: Path) -> None:
    """1 MB of packet headers that announce maximum lengths: read in bounded memory.

    The bound scales with the file (16 MB for 1 MB, as 64 MB was for the former 4 MB file): a reader
    that kept ~300 bytes per announced packet would exceed it; the streaming reader peaks near 20 kB."""
    path = tmp_path / "headers.tlog"
    path.write_bytes((b"\x00" * 8 + b"\xfd\xff\x00\x00\x00\x01\x01\x1e\x00\x00") * 50_000)
    tracemalloc.start()
    try:
        kind, _ = read_outcome(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert kind == "error" and peak < 16e6


def test_label_reports_each_damaged_file(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    folder = tmp_path / "logs"
    folder.mkdir()
    good = ["quadcopter.tlog", "fixed-wing.bin"]
    for name in good:
        (folder / name).write_bytes(BLOBS[name])
    bad = {
        "empty.tlog": b"",
        "picture.tlog": PNG_HEAD + b"\x00" * 300,
        "cut.bin": BLOBS["helicopter.bin"][:100],
        "noise.bin": bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)),
        "zeros.tlog": b"\x00" * 2000,
    }
    for name, data in bad.items():
        (folder / name).write_bytes(data)
    result = CliRunner().invoke(cli, ["label", str(folder), "--format", "json"])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    stdout = result.stdout if hasattr(result, "stdout") else result.output
    rows = json.loads(stdout[stdout.index("["):stdout.rindex("]") + 1])
    by_file = {}
    for row in rows:
        by_file.setdefault(Path(row["file"]).name, []).append(row)
    assert set(by_file) == set(good) | set(bad)
    for name in bad:
        (row,) = by_file[name]
        assert row["error"] and "\n" not in row["error"] and row["label"] in (None, ""), row
    for name in good:
        assert all(not r["error"] and r["label"] for r in by_file[name]), by_file[name]


def test_damaged_dataflash_prints_nothing_and_threads_restore_the_streams(tmp_path: Path, capfd) -> None:
    """DFReader's complaints about a damaged log never reach stdout/stderr (they would corrupt --format json),
    and readers in several threads at once leave sys.stdout, sys.stderr and fd 2 as they found them."""
    import os
    import sys
    import threading

    b = bytearray(BLOBS["quadcopter.bin"])
    for i in range(0, len(b), 997):
        b[i] ^= 0x5A
    paths = []
    for k in range(6):
        p = tmp_path / f"damaged{k}.bin"
        p.write_bytes(bytes(b))
        paths.append(p)
    before = (sys.stdout, sys.stderr, os.fstat(2).st_ino)
    errors: list[str] = []

    def work(p: Path) -> None:
        for _ in range(3):
            kind, text = read_outcome(p)
            if kind == "crash":
                errors.append(text)

    threads = [threading.Thread(target=work, args=(p,)) for p in paths]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    assert not errors
    assert (sys.stdout, sys.stderr, os.fstat(2).st_ino) == before
    out, err = capfd.readouterr()
    assert "bad header" not in out + err and "bad msg" not in out + err, (out[-500:], err[-500:])


def test_quiet_redirection_survives_interleaved_readers() -> None:
    """Two readers entering and leaving out of order (as threads do) restore the real streams."""
    import os
    import sys

    from mavclass.telemetry import dataflash

    before = (sys.stdout, sys.stderr, os.fstat(2).st_ino)
    a, b = dataflash._quiet(), dataflash._quiet()
    a.__enter__()
    b.__enter__()
    a.__exit__(None, None, None)  # the first one leaves while the second still reads
    assert sys.stdout is not before[0]  # still quiet for the second
    b.__exit__(None, None, None)
    assert (sys.stdout, sys.stderr, os.fstat(2).st_ino) == before
