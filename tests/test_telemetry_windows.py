"""Window builder: fixed grid, yaw unwrapped, segments at reboots and gaps, loss degrades gracefully."""

from __future__ import annotations

import numpy as np
import pytest

from mavclass.telemetry.derivatives import estimate_derivatives, savgol_length
from mavclass.telemetry.track import Track
from mavclass.telemetry.windows import build_windows, common_spans, latest_window


def smooth(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A smooth 12-state trajectory and its analytic derivative (yaw turning through +-180 deg)."""
    z = np.zeros_like(t)
    x = np.stack([20 * np.sin(0.3 * t), 15 * np.cos(0.2 * t), -10 - 2 * np.sin(0.5 * t),
                  6 * np.cos(0.3 * t), -3 * np.sin(0.2 * t), -np.cos(0.5 * t),
                  0.3 * np.sin(1.1 * t), 0.2 * np.cos(0.7 * t), 2.0 + 0.8 * t,
                  0.5 * np.sin(2 * t), 0.3 * np.cos(1.5 * t), 0.8 + 0.2 * np.sin(t)], -1)
    d = np.stack([6 * np.cos(0.3 * t), -3 * np.sin(0.2 * t), -np.cos(0.5 * t),
                  -1.8 * np.sin(0.3 * t), -0.6 * np.cos(0.2 * t), 0.5 * np.sin(0.5 * t),
                  0.33 * np.cos(1.1 * t), -0.14 * np.sin(0.7 * t), 0.8 + z,
                  np.cos(2 * t), -0.45 * np.sin(1.5 * t), 0.2 * np.cos(t)], -1)
    return x, d


def telemetry(seconds: float, rate: float, rng: np.random.Generator, loss: float = 0.0,
              boot_ms: float = 30_000.0) -> Track:
    def times() -> np.ndarray:
        n = int(seconds * rate)
        t = (np.arange(n) + rng.uniform(-0.05, 0.05, n)) / rate
        ms = np.round(boot_ms + 1000 * t)
        return ms[rng.random(n) >= loss]
    pt, at = times(), times()
    sp, _ = smooth((pt - boot_ms) / 1000)
    sa, _ = smooth((at - boot_ms) / 1000)
    att = sa[:, 6:].copy()
    att[:, 2] = (att[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return Track.from_arrays(pt, sp[:, :6].astype(np.float32), at, att.astype(np.float32))


def _errors(wb, boot_ms: float = 30_000.0) -> tuple[np.ndarray, np.ndarray]:
    tg = wb.t_start[:, None] + np.arange(wb.states.shape[1]) / wb.rate - boot_ms / 1000
    s, d = smooth(tg)
    ds = wb.states - s
    ds[..., 8] = (ds[..., 8] + np.pi) % (2 * np.pi) - np.pi
    return np.abs(ds), np.abs(wb.derivatives - d)


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_grid_states_and_derivatives(loss: float) -> None:
    tr = telemetry(62.0, 25.0, np.random.default_rng(1), loss)
    wb = build_windows(tr, seconds=10.0, rate=25.0)
    assert wb.states.shape == (6, 250, 12) and wb.rate == 25.0
    np.testing.assert_allclose(np.diff(wb.t_start), 10.0)
    es, ed = _errors(wb)
    assert es.max() < (2e-3 if loss == 0 else 5e-3)  # float32 + resampling
    assert ed.max() < (0.02 if loss == 0 else 0.05)
    # yaw turns 0.8 rad/s through +-180 deg: unwrapped, continuous in every window
    assert np.abs(np.diff(wb.states[..., 8], axis=1)).max() < 0.1
    assert (wb.motion > 1).all()


def test_hop_and_latest_window() -> None:
    tr = telemetry(30.0, 25.0, np.random.default_rng(2))
    wb = build_windows(tr, seconds=10.0, rate=20.0, hop=2.5)
    assert wb.states.shape[1] == 200 and len(wb) == 9  # starts 0, 2.5, ... 20 s in a 29.96 s span
    lw = latest_window(tr, seconds=10.0, rate=20.0)
    assert len(lw) == 1
    _, lo, hi = common_spans(tr)[-1]
    assert lw.t_start[0] == pytest.approx((hi - 199 * 50.0) / 1000.0)
    es, ed = _errors(lw)
    assert es.max() < 2e-3 and ed.max() < 0.02
    assert len(latest_window(tr, seconds=40.0)) == 0


def test_reboot_and_gap_split_windows() -> None:
    rng = np.random.default_rng(3)
    a = telemetry(25.0, 25.0, rng, boot_ms=400_000.0)
    b = telemetry(25.0, 25.0, rng, boot_ms=5_000.0)  # rebooted: time goes back
    tr = Track.from_arrays(
        np.concatenate([a.position.time_ms, b.position.time_ms]),
        np.concatenate([a.position.values, b.position.values]),
        np.concatenate([a.attitude.time_ms, b.attitude.time_ms]),
        np.concatenate([a.attitude.values, b.attitude.values]),
    )
    assert tr.segments() == [0, 1]
    wb = build_windows(tr, 10.0, 25.0)
    assert len(wb) == 4  # 2 per 25 s segment, none across the reboot
    assert sorted(set(np.round(wb.t_start // 100))) == [0, 4]
    # a 3 s hole in the position stream splits the span
    pt, pv = a.position.time_ms, a.position.values
    hole = (pt > 402_000) & (pt < 405_000)
    gap = Track.from_arrays(pt[~hole], pv[~hole], a.attitude.time_ms, a.attitude.values)
    spans = common_spans(gap, max_gap=1.0)
    assert len(spans) == 2 and spans[0][2] <= 402_000 and spans[1][1] >= 405_000
    assert len(build_windows(gap, 10.0, 25.0)) == 1  # 2 s and 19.96 s spans: one 10 s window
    assert len(common_spans(gap, max_gap=5.0)) == 1


def test_empty_and_short_tracks_give_empty_batches() -> None:
    empty = Track()
    assert len(build_windows(empty)) == 0 and len(latest_window(empty)) == 0
    short = telemetry(5.0, 25.0, np.random.default_rng(4))
    wb = build_windows(short, seconds=10.0, rate=25.0)
    assert wb.states.shape == (0, 250, 12)


def test_savgol_length_adapts_to_rate() -> None:
    assert savgol_length(25.0) % 2 == 1 and savgol_length(100.0) % 2 == 1
    assert savgol_length(100.0) / 100.0 == pytest.approx(savgol_length(25.0) / 25.0, abs=0.05)
    x = np.linspace(0, 1, 7)[:, None] ** 2
    np.testing.assert_allclose(estimate_derivatives(x, 6.0), 2 * np.linspace(0, 1, 7)[:, None], atol=1e-9)


def test_long_spans_in_blocks_equal_one_pass(monkeypatch) -> None:
    import mavclass.telemetry.windows as w

    tr = telemetry(1300.0, 25.0, np.random.default_rng(5), loss=0.1)
    blocks = build_windows(tr, 10.0, 25.0, hop=3.0)
    monkeypatch.setattr(w, "_BLOCK_S", 10**9)
    whole = build_windows(tr, 10.0, 25.0, hop=3.0)
    assert len(blocks) == len(whole) == 430
    np.testing.assert_array_equal(blocks.t_start, whole.t_start)
    np.testing.assert_allclose(blocks.states, whole.states, atol=1e-8)
    np.testing.assert_allclose(blocks.derivatives, whole.derivatives, atol=1e-8)
    y0 = blocks.states[:, 0, 8]
    assert (y0 >= -np.pi).all() and (y0 < np.pi).all()


def test_one_stray_packet_does_not_cost_windows() -> None:
    """A delayed or spoofed packet with a far-off time in one stream only: same windows as without it."""
    clean = telemetry(40.0, 25.0, np.random.default_rng(6))
    pt, pv = clean.position.time_ms.copy(), clean.position.values.copy()
    at, av = clean.attitude.time_ms, clean.attitude.values
    for stray in (pt[0] - 20_000.0, pt[-1] + 600_000.0):  # from the past, from the future
        i = len(pt) // 2
        t2 = np.insert(pt, i, stray)
        v2 = np.insert(pv, i, pv[i], axis=0)
        tr = Track.from_arrays(t2, v2, at, av)
        assert tr.segments() == [0] and tr.dropped == {"stray_time": 1}
        a, b = build_windows(tr, 10.0, 25.0), build_windows(clean, 10.0, 25.0)
        assert len(a) == len(b) == 3
        np.testing.assert_array_equal(a.states, b.states)
