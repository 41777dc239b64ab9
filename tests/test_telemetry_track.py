"""Track: bounded streams, reboots, duplicates, reordering and bad values counted by reason."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavclass.telemetry.track import REBOOT_TOLERANCE_MS, Track, attitude_stream, position_stream


def _rows(n: int, t0: float = 1000.0, dt: float = 40.0) -> tuple[np.ndarray, np.ndarray]:
    t = t0 + dt * np.arange(n)
    v = np.column_stack([np.arange(n) * 0.1 + c for c in range(6)]).astype(np.float32) * 0.01
    return t, v


def test_push_and_extend_agree() -> None:
    t, v = _rows(3000)
    a, b = position_stream(), position_stream()
    for ti, row in zip(t, v, strict=True):
        a.push(ti, *row.tolist())
    b.extend(t, v)
    assert len(a) == len(b) == 3000
    np.testing.assert_array_equal(a.time_ms, b.time_ms)
    np.testing.assert_array_equal(a.values, b.values)
    assert a.values.dtype == np.float32 and a.time_ms.dtype == np.float64


def test_bad_values_dropped_by_reason() -> None:
    t, v = _rows(10)
    v = v.astype(np.float64)
    v[1, 0] = np.nan
    v[2, 3] = np.inf
    v[3, 1] = 2e6  # position
    v[4, 4] = 600.0  # velocity
    t[5] = -5.0
    s = position_stream()
    s.extend(t, v)
    assert len(s) == 5
    assert s.dropped == {"non_finite": 2, "position_range": 1, "velocity_range": 1, "time_range": 1}
    a = attitude_stream()
    t, v = _rows(4)
    v = v.astype(np.float64)
    v[0, 2] = 7.0  # angle beyond 2 pi
    v[1, 5] = 150.0  # rate
    a.extend(t, v)
    assert a.dropped == {"angle_range": 1, "rate_range": 1} and len(a) == 2


def test_duplicates_reordered_and_reboot() -> None:
    s = position_stream()
    row = [0.0] * 6
    times = [1000, 1040, 1040, 1080, 1060, 1120, 20, 60, 60, 100]
    for t in times:
        s.push(t, *row)
    assert s.time_ms.tolist() == [1000, 1040, 1080, 1120, 20, 60, 100]
    assert s.segment.tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert s.dropped == {"duplicate": 2, "reordered": 1}
    # older by more than the tolerance is a reboot, not a late packet, once the next sample confirms it
    s2 = position_stream()
    s2.extend(np.array([5000.0, 5040.0, 5040.0 - REBOOT_TOLERANCE_MS - 1]), np.zeros((3, 6)))
    assert s2.segment.tolist() == [0, 0] and s2.received == 2  # the candidate waits
    s2.push(5040.0 - REBOOT_TOLERANCE_MS - 1 - 400, *row)  # not the new clock going on: a stray
    s2.flush()
    assert s2.dropped == {"stray_time": 1} and s2.segment.tolist() == [0, 0]
    s2.push(5040.0 - REBOOT_TOLERANCE_MS - 1 - 360, *row)  # now it goes on: a reboot
    assert s2.segment.tolist() == [0, 0, 1, 1] and s2.received == 5 and s2.dropped == {"stray_time": 1}


def test_stray_packets_do_not_split_a_stream() -> None:
    """One packet from the past or the future (delayed, spoofed) is dropped; real jumps are kept."""
    row = [0.0] * 6
    s = position_stream()
    for t in [100_000, 100_040, 3_000, 100_080, 900_000, 100_120, 100_160]:
        s.push(t, *row)
    assert s.time_ms.tolist() == [100_000, 100_040, 100_080, 100_120, 100_160]
    assert s.segment.tolist() == [0] * 5 and s.dropped == {"stray_time": 2}
    # a real gap (the link was down 30 s) is kept once the next sample confirms it
    g = position_stream()
    g.extend(np.array([1000.0, 1040.0, 31_040.0, 31_080.0, 31_120.0]), np.zeros((5, 6)))
    assert g.time_ms.tolist() == [1000, 1040, 31_040, 31_080, 31_120] and g.segment.tolist() == [0] * 5
    # a reboot whose first new packets come with late old ones still splits once
    r = position_stream()
    for t in [50_000, 50_040, 200, 49_990, 240, 280]:
        r.push(t, *row)
    assert r.time_ms.tolist() == [50_000, 50_040, 200, 240, 280] and r.segment.tolist() == [0, 0, 1, 1, 1]
    assert r.dropped == {"reordered": 1}


def test_file_cap_counts_drops_and_ring_keeps_latest() -> None:
    t, v = _rows(1000)
    s = position_stream(capacity=300)
    s.extend(t[:200], v[:200])
    s.extend(t[200:], v[200:])
    assert len(s) == 300 and s.dropped == {"capacity": 700}
    np.testing.assert_array_equal(s.time_ms, t[:300])
    r = position_stream(capacity=300, ring=True)
    for i in range(0, 1000, 7):
        r.extend(t[i:i + 7], v[i:i + 7])
    assert len(r) == 300 and not r.dropped
    np.testing.assert_array_equal(r.time_ms, t[-300:])
    np.testing.assert_array_equal(r.values, v[-300:])
    assert r._time.shape[0] <= 600  # bounded buffer
    big = position_stream(capacity=50, ring=True)
    big.extend(t, v)
    np.testing.assert_array_equal(big.time_ms, t[-50:])


def test_from_arrays_copy_and_summary() -> None:
    t, v = _rows(500)
    tr = Track.from_arrays(t, v, t + 3, v, key=(7, 1), mav_type=4)
    assert tr.declared == "helicopter" and tr.segments() == [0]
    assert tr.rates()["position"] == pytest.approx(25.0)
    c = tr.copy(last_seconds=2.0)
    assert len(c.position) == 51 and c.position.time_ms[-1] == t[-1]
    c.position.push(t[-1] + 40, *([0.0] * 6))
    assert len(tr.position) == 500  # independent
    s = tr.summary()
    assert s["system_id"] == 7 and s["position_samples"] == 500 and s["dropped"] == {}
    assert tr.duration() == pytest.approx((t[-1] - t[0] - 3) / 1000.0)


_times = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.integers(-10, 2**33).map(float), st.sampled_from([0.0, 40.0, 40.0, 80.0, 5e9]))
_vals = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 10), st.just(1e7))


@settings(max_examples=150, deadline=None)
@given(rows=st.lists(st.tuples(_times, st.lists(_vals, min_size=6, max_size=6)), max_size=120),
       capacity=st.integers(1, 60), ring=st.booleans(), chunk=st.integers(1, 50))
def test_stream_invariants_under_hostile_input(rows, capacity, ring, chunk) -> None:
    """Whatever arrives: no exception, bounded, every offered sample stored or counted, order kept."""
    s = attitude_stream(capacity=capacity, ring=ring) if chunk % 2 else position_stream(capacity=capacity, ring=ring)
    for i in range(0, len(rows), chunk):
        part = rows[i:i + chunk]
        if chunk % 3 == 0:
            for t, v in part:
                s.push(t, *v)
        else:
            s.extend(np.array([t for t, _ in part]), np.array([v for _, v in part], dtype=np.float64).reshape(-1, 6))
    t, v, seg = s.time_ms, s.values, s.segment
    assert len(t) <= capacity and s._time.shape[0] <= 2 * capacity + 256
    assert np.isfinite(t).all() and np.isfinite(v).all()
    assert s.received + (0 if s._carry_t is None else len(s._carry_t)) == len(rows)
    assert s._carry_t is None or len(s._carry_t) == 1  # at most one sample waits for confirmation
    assert s.received == s.accepted + sum(s.dropped.values())
    if not ring:
        assert len(t) == s.accepted
    assert (np.diff(seg) >= 0).all()
    for k in np.unique(seg):
        assert (np.diff(t[seg == k]) > 0).all()
