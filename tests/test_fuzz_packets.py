"""Fuzzing the packet-to-Track path (hypothesis, bounded): whatever bytes arrive, the link never raises,
and every Track it keeps holds only finite, in-range samples in time order within each segment."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.signing import enable_signing
from mavclass.telemetry.tlog import TelemetryFileError
from mavclass.telemetry.track import (
    ANGLE_LIMIT_RAD,
    MAX_TIME_MS,
    POSITION_LIMIT_M,
    RATE_LIMIT_RADS,
    VELOCITY_LIMIT_MS,
    attitude_stream,
)

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# the stream-level properties build streams of up to 400 samples per example: fewer draws, each
# still a whole stream with every kind of injection (the per-packet tests above keep 150)
STREAM_FUZZ = settings(FUZZ, max_examples=60)
floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


def check_track_invariants(link: LiveLink) -> None:
    assert link.stats()["vehicles"] <= link.max_vehicles
    for tr in link.snapshot(last_seconds=None).values():
        for s, limits in ((tr.position, (POSITION_LIMIT_M, VELOCITY_LIMIT_MS)),
                          (tr.attitude, (ANGLE_LIMIT_RAD, RATE_LIMIT_RADS))):
            t, v, seg = s.time_ms, s.values, s.segment
            assert len(t) <= s.capacity
            assert np.isfinite(t).all() and np.isfinite(v).all()
            assert ((t >= 0) & (t < MAX_TIME_MS)).all()
            assert (np.abs(v[:, :3]) <= limits[0]).all() and (np.abs(v[:, 3:]) <= limits[1]).all()
            assert (np.diff(seg) >= 0).all()
            same = np.diff(seg) == 0
            assert (np.diff(t)[same] > 0).all()  # strictly increasing inside a segment


@pytest.fixture(scope="module")
def link():
    lk = LiveLink("udpin:127.0.0.1:0", max_vehicles=16, start=False)
    yield lk
    lk.stop()


@st.composite
def packets(draw) -> bytes:
    """A valid MAVLink 1 or 2 packet (maybe signed) of a telemetry message with arbitrary field values."""
    v1 = draw(st.booleans())
    mod = mavlink1 if v1 else mavlink2
    mav = mod.MAVLink(None, srcSystem=draw(st.integers(0, 255)), srcComponent=draw(st.integers(0, 255)))
    mav.seq = draw(st.integers(0, 255))
    if not v1 and draw(st.booleans()):
        enable_signing(mav, "fuzz")
    t = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.sampled_from(["attitude", "position", "heartbeat", "sys_status"]))
    if kind == "attitude":
        msg = mav.attitude_encode(t, *draw(st.lists(floats, min_size=6, max_size=6)))
    elif kind == "position":
        msg = mav.local_position_ned_encode(t, *draw(st.lists(floats, min_size=6, max_size=6)))
    elif kind == "heartbeat":
        msg = mav.heartbeat_encode(draw(st.integers(0, 255)), draw(st.integers(0, 255)), 0, 0, 4)
    else:
        msg = mav.sys_status_encode(*draw(st.lists(st.integers(0, 100), min_size=13, max_size=13)))
    return msg.pack(mav)


@st.composite
def mutated(draw) -> bytes:
    """A packet truncated, bit-flipped, glued to garbage or to other packets."""
    parts = draw(st.lists(packets(), min_size=1, max_size=4))
    data = bytearray(b"".join(parts))
    op = draw(st.sampled_from(["none", "truncate", "flip", "garbage", "all"]))
    if op in ("truncate", "all"):
        data = data[: draw(st.integers(0, len(data)))]
    if op in ("flip", "all") and data:
        for i in draw(st.lists(st.integers(0, len(data) - 1), max_size=8)):
            data[i] ^= 1 << draw(st.integers(0, 7))
    if op in ("garbage", "all"):
        data = bytearray(draw(st.binary(max_size=40))) + data + bytearray(draw(st.binary(max_size=40)))
    return bytes(data)


@FUZZ
@given(data=st.binary(max_size=600))
def test_random_bytes(link: LiveLink, data: bytes) -> None:
    n = link.datagrams
    link.feed(data)
    assert link.datagrams == n + 1
    check_track_invariants(link)


@FUZZ
@given(data=mutated())
def test_mutated_packets(link: LiveLink, data: bytes) -> None:
    link.feed(data)
    check_track_invariants(link)
    assert link.error is None


@FUZZ
@given(data=mutated())
def test_stream_reader_path(data: bytes) -> None:
    """The byte-stream path (TCP, serial, files) of pymavlink's recv_msg, through the link's stream reader."""
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".raw") as f:
        f.write(data)
        f.flush()
        try:
            lk = LiveLink(f.name, start=False, heartbeat=False)
        except TelemetryFileError as exc:  # pymavlink's file reader could not index it: a clean error
            assert "\n" not in str(exc)
            return
        try:
            read = lk._stream_reader()
            for _ in range(20):  # bounded: a file never blocks
                msgs = read(512)
                if not msgs:
                    break
                with lk._lock:
                    for m in msgs:
                        lk._handle(m, 0.0)
            check_track_invariants(lk)
        finally:
            lk.stop()


@FUZZ
@given(pkt=packets(), flips=st.lists(st.integers(0, 10_000), min_size=1, max_size=4))
def test_altered_signed_packets_never_accepted(pkt: bytes, flips: list[int]) -> None:
    """Any bit flipped in a signed packet: rejected (CRC or signature), never a Track."""
    mav = enable_signing(mavlink2.MAVLink(None, srcSystem=9, srcComponent=1), "fuzz")
    good = mav.attitude_encode(1000, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav)
    bad = bytearray(good)
    for f in flips:
        bad[f % len(bad)] ^= 1 << (f % 8)
    if bytes(bad) == good:
        return
    lk = LiveLink("udpin:127.0.0.1:0", start=False, signing_key="fuzz")
    try:
        lk.feed(bytes(bad))
        lk.feed(pkt)  # a random packet signed with the same key but whatever values: checked like any other
        assert (9, 1) not in lk.keys() and (9, 1) not in lk._probation
        check_track_invariants(lk)
    finally:
        lk.stop()


@STREAM_FUZZ
@given(rows=st.lists(st.tuples(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                         st.integers(-10, 2**33).map(float)),
                               st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6)),
                     max_size=300),
       cap=st.integers(1, 64), ring=st.booleans(), block=st.integers(1, 50))
def test_stream_accounting(rows: list, cap: int, ring: bool, block: int) -> None:
    """Every sample offered is stored or dropped by reason, time order holds, capacity holds."""
    s = attitude_stream(capacity=cap, ring=ring)
    for lo in range(0, len(rows), block):
        chunk = rows[lo:lo + block]
        s.extend(np.array([r[0] for r in chunk]), np.array([r[1] for r in chunk]).reshape(-1, 6))
    t, seg = s.time_ms, s.segment
    assert len(t) <= cap
    same = np.diff(seg) == 0
    assert (np.diff(t)[same] > 0).all() and (np.diff(seg) >= 0).all()
    assert np.isfinite(s.values).all()
    assert s.received == s.accepted + sum(s.dropped.values())  # a ring's forgotten samples stay accepted


@STREAM_FUZZ
@given(n=st.integers(50, 400), injections=st.lists(st.tuples(st.integers(0, 399), st.integers(1, 8),
                                                             st.integers(-600_000, 600_000)), max_size=6),
       block=st.integers(1, 64))
def test_injected_runs_never_split_an_honest_stream(n: int, injections: list, block: int) -> None:
    """Runs of up to 8 samples on another clock (replays, forgeries) injected into a regular stream:
    every honest sample is kept and the stream stays one segment."""
    honest = [(100_000.0 + 40 * k, float(k)) for k in range(n)]
    rows: list[tuple[float, float]] = []
    inject = {at: (count, shift) for at, count, shift in injections}
    for k, row in enumerate(honest):
        rows.append(row)
        if k in inject and k < n - 1:
            count, shift = inject[k]
            if abs(shift) <= 1200:  # within the tolerance the stream cannot tell: not this test
                shift = 5000 if shift >= 0 else -5000
            rows += [(row[0] + shift + 40 * j, -1.0) for j in range(count)]
    s = attitude_stream()
    for lo in range(0, len(rows), block):
        chunk = rows[lo:lo + block]
        vals = np.zeros((len(chunk), 6))
        vals[:, 0] = [r[1] / 1000 for r in chunk]
        s.extend(np.array([r[0] for r in chunk]), vals)
    s.flush()
    kept = s.values[:, 0]
    assert set(np.unique(s.segment).tolist()) == {0}, (s.dropped, np.unique(s.segment))
    assert np.array_equal(s.time_ms, np.array([h[0] for h in honest])), s.dropped
    assert (kept >= 0).all()


@STREAM_FUZZ
@given(n=st.integers(50, 400), forged=st.lists(st.tuples(st.integers(0, 390), st.integers(130, 990)), max_size=5,
                                                unique_by=lambda f: f[0] // 10),
       block=st.integers(1, 64))
def test_forged_samples_a_little_ahead_cost_a_few_samples(n: int, forged: list, block: int) -> None:
    """A packet forged up to 1 s ahead of the clock (within the reordering tolerance, but more than LATE_RUN
    honest periods ahead) is unmasked by the honest samples that follow: it is dropped, and costs at most
    LATE_RUN honest samples, not a second of them. (Forged less far ahead, it is one more sample between
    honest ones, indistinguishable from reordering.)"""
    from mavclass.telemetry.track import LATE_RUN

    rows: list[tuple[float, float]] = []
    at = dict(forged)
    for k in range(n):
        t = 100_000.0 + 40 * k
        rows.append((t, 0.1))
        if k in at and k < n - 12:
            rows.append((t + at[k] + 0.5, 1.0))  # half a ms off the honest grid: not a replay
    s = attitude_stream()
    for lo in range(0, len(rows), block):
        chunk = rows[lo:lo + block]
        vals = np.zeros((len(chunk), 6))
        vals[:, 0] = [r[1] for r in chunk]
        s.extend(np.array([r[0] for r in chunk]), vals)
    s.flush()
    n_forged = sum(1 for k in at if k < n - 12)
    assert (s.values[:, 0] < 0.5).all(), s.dropped  # no forged sample kept
    assert len(s) >= n - LATE_RUN * n_forged
    assert s.received == s.accepted + sum(s.dropped.values())
