"""Damaged DataFlash logs never leave a file handle open (no ResourceWarning), readable or not.

DFReader opens the file before parsing it in its constructor, so a damaged
FMT record that makes the constructor raise used to leak the handle until
garbage collection.
"""

from __future__ import annotations

import gc
import random
import warnings
from pathlib import Path

import pytest

from mavclass.telemetry.dataflash import read_dataflash
from mavclass.telemetry.tlog import TelemetryFileError, read_log

# the smallest sample log (27 kB, a sixth of quadcopter.bin): each variant is read whole, and the
# handle question does not depend on how long the log is
SAMPLE = Path(__file__).resolve().parent.parent / "logs" / "fixed-wing-ekf1-timems.bin"


def _flipped(data: bytes, seed: int, stop: int, step: int) -> bytes:
    """``data`` with random bytes written at a stride into its first ``stop`` bytes (the FMT records)."""
    rng = random.Random(seed)
    out = bytearray(data)
    for i in range(3, min(stop, len(out)), step):
        out[i] = rng.randrange(256)
    return bytes(out)


def damaged_variants() -> dict[str, bytes]:
    """Truncations, byte flips (in the FMT header and all over), empty and non-DataFlash files."""
    src = SAMPLE.read_bytes()
    out = {f"truncated-{cut}": src[:cut] for cut in (1, 2, 3, 89, 500, 5000, len(src) // 2, len(src) - 7)}
    out |= {f"fmt-flipped-{k}": _flipped(src, k, 3000, 7 + k) for k in range(8)}
    out |= {f"flipped-{k}": _flipped(src, 100 + k, len(src), 97 + k) for k in range(4)}
    out["zero-length"] = b""
    out["not-dataflash"] = b"this is a text file, not a log\n" * 50
    out["png"] = b"\x89PNG\r\n\x1a\n" + bytes(200)
    out["header-then-garbage"] = b"\xa3\x95\x80" + bytes(range(256)) * 4
    return out


def _read_quietly(path: Path, reader) -> str:
    try:
        reader(path)
    except TelemetryFileError:
        return "refused"
    return "read"


@pytest.mark.parametrize("reader", [read_dataflash, read_log], ids=["read_dataflash", "read_log"])
def test_damaged_logs_leave_no_open_handle(tmp_path, reader) -> None:
    outcomes = {}
    gc.collect()  # handles other tests left open warn now, not inside the check below
    with warnings.catch_warnings(record=True) as caught:
        # "always", not "error": an error raised in a finalizer is unraisable and would not be recorded
        warnings.simplefilter("always")
        for name, data in damaged_variants().items():
            path = tmp_path / f"{name}.bin"
            path.write_bytes(data)
            outcomes[name] = _read_quietly(path, reader)
            gc.collect()  # a leaked handle warns when its reader is collected
        gc.collect()
    leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)
             and str(tmp_path) in str(w.message)]  # this test's files (a worker runs other tests too)
    assert not leaks, leaks
    # the variants do exercise both paths: some logs refused by DFReader's constructor, some read
    assert "refused" in outcomes.values() and "read" in outcomes.values()
    assert outcomes["zero-length"] == outcomes["not-dataflash"] == "refused"
