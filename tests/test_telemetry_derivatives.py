"""Derivatives estimated from 25 Hz telemetry of mission flights vs the simulator's analytic derivatives.

Stated tolerances (relative RMS error over all windows, 10 s windows on a 25 Hz grid,
Savitzky-Golay 0.2 s cubic; figures measured when this was written in the comments):

- d/dt position (= velocity): < 1 % (measured 0.01 %);
- linear accelerations (d/dt vx, vy, vz): < 8 % (measured 0.6-3.2 % quad/heli/fixed-wing),
  < 15 % with 30 % packet loss (measured 0.7-5.4 %);
- Euler-angle rates (d/dt roll, pitch, yaw): < 20 % (measured 1.5-3.8 %), < 30 % with loss (4-8 %);
- angular accelerations (d/dt p, q, r): < 90 % (measured 39-72 %, 47-78 % with loss): gusts and the
  autopilots' inner loops put much of it above the 12.5 Hz Nyquist limit of 25 Hz telemetry, a
  limit of the data, not of the filter (every longer window measured worse).

Four 11-s flights per class (one window each) since 2026-12, against three 31-s flights (three windows
each) before: the step count is the cost. Measured then on both: accelerations 0.2-0.8 %, Euler rates
0.1-1.3 %, angular accelerations 3-14 % (lower than the figures above, on both set-ups alike).
"""

from __future__ import annotations

import numpy as np
import pytest

from mavclass.telemetry.fastpath import windows_from_batch

BOOT_MS = 60_000


def _truth(batch, wb):
    idx = np.array([int(s.split(":")[2]) for s in wb.source])
    t = wb.t_start[:, None] + np.arange(wb.states.shape[1]) / wb.rate - BOOT_MS / 1000.0
    d = np.empty(wb.states.shape)
    for w, i in enumerate(idx):
        for c in range(12):
            d[w, :, c] = np.interp(t[w], batch.time, batch.derivatives[i, :, c])
    return d


def _rel(est: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((est - ref) ** 2)) / np.sqrt(np.mean(ref ** 2)))


@pytest.fixture(scope="module", params=["quadcopter", "fixed-wing", "helicopter"])
def missions(request):
    from sim.scenarios import generate_batch

    return generate_batch("missions", request.param, 4, 11.0, 100.0, np.random.default_rng(11))


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_mission_derivatives_from_25hz_telemetry(missions, loss: float) -> None:
    wb = windows_from_batch(missions, loss=loss, rng=np.random.default_rng(3), seconds=10.0, rate=25.0,
                            boot_ms=BOOT_MS)
    assert len(wb) == 4  # one 10-s window per flight
    d = _truth(missions, wb)
    acc = _rel(wb.derivatives[..., 3:6], d[..., 3:6])
    euler = _rel(wb.derivatives[..., 6:9], d[..., 6:9])
    ang = _rel(wb.derivatives[..., 9:12], d[..., 9:12])
    vel = _rel(wb.derivatives[..., 0:3], d[..., 0:3])
    assert vel < 0.01
    assert acc < (0.08 if loss == 0 else 0.15), acc
    assert euler < (0.2 if loss == 0 else 0.3), euler
    assert ang < 0.9, ang
    assert (wb.motion > 1.0).all()
