"""The in-memory fast path gives the same Tracks and windows as encoding MAVLink bytes and decoding them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavclass.telemetry.fastpath import tracks_from_batch, windows_from_batch
from mavclass.telemetry.tlog import read_tlog
from mavclass.telemetry.windows import build_windows


def _batch(airframe: str, n: int, seconds: float = 12.0, seed: int = 0):
    from sim.scenarios import generate_batch

    return generate_batch("paper", airframe, n, seconds, 100.0, np.random.default_rng(seed))


@pytest.mark.parametrize("airframe", ["fixed-wing", "quadcopter"])
def test_fast_path_equals_bytes_path(tmp_path: Path, airframe: str) -> None:
    from sim.airframes import MAV_TYPES
    from sim.mavlink.encoder import EmittedVehicle, encode_stream
    from sim.mavlink.schedule import vehicle_telemetry
    from sim.mavlink.tlog_writer import write_tlog

    batch = _batch(airframe, 3)
    fast = tracks_from_batch(batch, 25.0, 20.0, rng=np.random.default_rng(7))
    # the bytes path: same schedule (same rng draws), packed by the emitter, decoded by our reader
    rng = np.random.default_rng(7)
    vehicles = [EmittedVehicle(sysid=i + 1, kind=airframe, declared_type=MAV_TYPES[airframe],
                               telemetry=vehicle_telemetry(batch.time, batch.states[i], 25.0, 20.0, 0.1, rng))
                for i in range(len(batch))]
    path = tmp_path / "fleet.tlog"
    write_tlog(path, encode_stream(vehicles), start_unix=1.7e9)
    slow = read_tlog(path)
    assert sorted(slow) == [(i + 1, 1) for i in range(len(batch))]
    for i, tr in enumerate(fast):
        other = slow[(i + 1, 1)]
        assert tr.key == other.key and tr.declared == other.declared == airframe
        for a, b in ((tr.position, other.position), (tr.attitude, other.attitude)):
            np.testing.assert_array_equal(a.time_ms, b.time_ms)
            np.testing.assert_array_equal(a.values, b.values)
            assert a.dropped == b.dropped
        wf, ws = build_windows(tr, 5.0, 25.0, hop=2.0), build_windows(other, 5.0, 25.0, hop=2.0)
        assert len(wf) == len(ws) and len(wf) >= (4 if airframe == "fixed-wing" else 0)
        np.testing.assert_array_equal(wf.states, ws.states)
        np.testing.assert_array_equal(wf.derivatives, ws.derivatives)
        np.testing.assert_array_equal(wf.t_start, ws.t_start)


def _truth(batch, wb, boot_ms: int) -> tuple[np.ndarray, np.ndarray]:
    """The simulator's states and analytic derivatives at each window's grid times."""
    idx = np.array([int(s.split(":")[2]) for s in wb.source])
    t = wb.t_start[:, None] + np.arange(wb.states.shape[1]) / wb.rate - boot_ms / 1000.0
    states = np.empty(wb.states.shape)
    derivs = np.empty(wb.states.shape)
    for w, i in enumerate(idx):
        for c in range(12):
            y = np.unwrap(batch.states[i, :, c]) if c in (6, 8) else batch.states[i, :, c]
            states[w, :, c] = np.interp(t[w], batch.time, y)
            derivs[w, :, c] = np.interp(t[w], batch.time, batch.derivatives[i, :, c])
    return states, derivs


def test_windows_from_batch_loss_and_sources() -> None:
    batch = _batch("fixed-wing", 4, seconds=12.0, seed=1)
    clean = windows_from_batch(batch, rng=np.random.default_rng(2), seconds=10.0, rate=25.0, boot_ms=60_000)
    assert len(clean) == 4 and clean.states.shape == (4, 250, 12)
    assert [s.split(":")[2] for s in clean.source] == ["0", "1", "2", "3"]
    lossy = windows_from_batch(batch, loss=0.3, rng=np.random.default_rng(2), seconds=10.0, rate=25.0,
                               boot_ms=60_000)
    assert len(lossy) == 4  # 30% loss degrades, does not break
    errs = {}
    for name, wb in (("clean", clean), ("lossy", lossy)):
        s, d = _truth(batch, wb, 60_000)
        ds = wb.states - s
        ds[..., 8] = (ds[..., 8] + np.pi) % (2 * np.pi) - np.pi
        rms = np.sqrt(np.mean((wb.derivatives - d) ** 2)) / np.sqrt(np.mean(d ** 2))
        errs[name] = (np.abs(ds[..., :9]).max(), np.sqrt(np.mean(ds[..., 9:] ** 2)), rms)
    # float32 + spline resampling; 30% loss widens the spline's spacing (worst at manoeuvre onsets)
    assert errs["clean"][0] < 0.01 and errs["clean"][1] < 0.005
    assert errs["lossy"][0] < 0.5 and errs["lossy"][1] < 0.1
    # derivatives (all 12, relative RMS) from 25 Hz telemetry vs the simulator's analytic ones
    assert errs["clean"][2] < 0.03 and errs["clean"][2] < errs["lossy"][2] < 0.15
    assert len(windows_from_batch(batch, rng=np.random.default_rng(2), seconds=20.0)) == 0
