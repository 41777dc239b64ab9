"""When a simulated autopilot sends each message, and what the message carries, without any bytes.

Real autopilots stream LOCAL_POSITION_NED and ATTITUDE at their own rates,
with jittery send times, float32 fields and an integer-millisecond
``time_boot_ms``. :func:`vehicle_telemetry` reproduces exactly that from a
simulated trajectory, fast enough to run on tens of thousands of training
flights; the MAVLink encoder (:mod:`sim.mavlink.encoder`) packs these same
samples into bytes, so the in-memory path and the bytes path carry the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.state import YAW

HEARTBEAT_RATE_HZ = 1.0


@dataclass
class VehicleTelemetry:
    """What one vehicle sends, as arrays: message times (ms since the autopilot booted) and values.

    ``position`` columns are LOCAL_POSITION_NED x, y, z, vx, vy, vz; ``attitude``
    columns are ATTITUDE roll, pitch, yaw (wrapped to [-pi, pi)), rollspeed,
    pitchspeed, yawspeed. Times are strictly increasing within each stream.
    ``boot_ms`` is ``time_boot_ms`` at trajectory time 0, so a message's
    trajectory time is ``(time_ms - boot_ms) / 1000``.
    """

    position_time_ms: np.ndarray  # (n,) int64
    position: np.ndarray  # (n, 6) float32
    attitude_time_ms: np.ndarray  # (m,) int64
    attitude: np.ndarray  # (m, 6) float32
    heartbeat_time_ms: np.ndarray  # (h,) int64
    boot_ms: int

    def seconds(self, time_ms: np.ndarray) -> np.ndarray:
        """Trajectory time (s) of message times in ms since boot."""
        return (np.asarray(time_ms, dtype=np.int64) - self.boot_ms) / 1000.0


def wrap_pi(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi), as ATTITUDE.yaw is sent."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def canonical_euler(attitude: np.ndarray) -> np.ndarray:
    """Bring (roll, pitch, yaw) columns into the ranges an autopilot reports.

    Tumbling open-loop runs integrate roll and pitch to hundreds of radians;
    ATTITUDE carries the same orientation as roll in [-pi, pi], pitch in
    [-pi/2, pi/2], yaw in [-pi, pi]. Rows already in range are left untouched
    (bit for bit); the others are re-expressed through their rotation.
    """
    out = np.array(attitude, dtype=np.float64)
    bad = (np.abs(out[:, 0]) > np.pi) | (np.abs(out[:, 1]) > np.pi / 2)
    if bad.any():
        from scipy.spatial.transform import Rotation  # ~1 s to import: only for tumbling runs

        rot = Rotation.from_euler("ZYX", out[bad][:, [2, 1, 0]])
        out[bad, 2::-1] = rot.as_euler("ZYX")
    return out


def message_times_ms(
    t_start: float, t_end: float, rate: float, jitter: float, rng: np.random.Generator, boot_ms: int
) -> np.ndarray:
    """Send times (int64 ms since boot) of one stream at ``rate`` Hz inside [t_start, t_end].

    A random phase, then each message offset uniformly by up to +-jitter/2 of a
    period: timing varies like a real scheduler's but a stream never reorders.
    """
    if not rate > 0:
        raise ValueError(f"message rate must be positive, got {rate}")
    if not 0.0 <= jitter < 1.0:
        raise ValueError(f"jitter must be a fraction of a period in [0, 1), got {jitter}")
    period = 1.0 / rate
    n = int(np.floor((t_end - t_start) * rate)) + 2
    nominal = t_start + (rng.uniform(0.0, 1.0) + np.arange(n)) * period
    t = nominal + rng.uniform(-0.5, 0.5, size=n) * jitter * period
    ms = boot_ms + np.round(t * 1000.0).astype(np.int64)
    lo = boot_ms + int(np.ceil(t_start * 1000.0 - 1e-9))
    hi = boot_ms + int(np.floor(t_end * 1000.0 + 1e-9))
    ms = ms[(ms >= lo) & (ms <= hi)]
    # millisecond rounding may only collide at very high rates; keep strictly increasing
    keep = np.concatenate(([True], np.diff(ms) > 0)) if ms.size else np.zeros(0, bool)
    return ms[keep]


def interpolate_states(
    time: np.ndarray, states: np.ndarray, t: np.ndarray, columns: slice = slice(0, 12)
) -> np.ndarray:
    """Linear interpolation of ``states[:, columns]`` of a (T, 12) trajectory at times ``t``.

    If the columns include yaw, it is unwrapped before interpolating and
    wrapped to [-pi, pi) after, so a yaw crossing +-180 deg does not sweep back.
    """
    time = np.asarray(time, dtype=np.float64)
    x = np.array(states[:, columns], dtype=np.float64)
    yaw = YAW - (columns.start or 0)
    has_yaw = 0 <= yaw < x.shape[1]
    if has_yaw:
        x[:, yaw] = np.unwrap(x[:, yaw])
    t = np.asarray(t, dtype=np.float64)
    idx = np.clip(np.searchsorted(time, t, side="right") - 1, 0, len(time) - 2)
    span = time[idx + 1] - time[idx]
    w = np.clip((t - time[idx]) / span, 0.0, 1.0)[:, None]
    out = x[idx] * (1.0 - w) + x[idx + 1] * w
    if has_yaw:
        out[:, yaw] = wrap_pi(out[:, yaw])
    return out


def vehicle_telemetry(
    time: np.ndarray,
    states: np.ndarray,
    position_rate: float = 25.0,
    attitude_rate: float = 25.0,
    jitter: float = 0.1,
    rng: np.random.Generator | None = None,
    boot_ms: int | None = None,
) -> VehicleTelemetry:
    """The LOCAL_POSITION_NED / ATTITUDE / HEARTBEAT samples one vehicle sends while flying a trajectory.

    ``time`` (T,) in seconds and ``states`` (T, 12) canonical state. Each
    message's value is the trajectory interpolated at the message's own
    (integer-ms) ``time_boot_ms``, then rounded to float32 as MAVLink carries
    it. ``boot_ms`` defaults to a random uptime of 20 s to 20 min.
    """
    rng = np.random.default_rng() if rng is None else rng
    time = np.asarray(time, dtype=np.float64)
    states = np.asarray(states)
    if time.ndim != 1 or time.size < 2 or states.shape != (time.size, 12):
        raise ValueError(f"need time (T,) with T >= 2 and states (T, 12); got {time.shape}, {states.shape}")
    if boot_ms is None:
        boot_ms = int(rng.integers(20_000, 1_200_000))
    boot_ms = int(boot_ms)
    if boot_ms + time[0] * 1000.0 < 0:
        raise ValueError("time_boot_ms would be negative")
    t0, t1 = float(time[0]), float(time[-1])
    pos_ms = message_times_ms(t0, t1, position_rate, jitter, rng, boot_ms)
    att_ms = message_times_ms(t0, t1, attitude_rate, jitter, rng, boot_ms)
    hb_ms = message_times_ms(t0, t1, HEARTBEAT_RATE_HZ, jitter, rng, boot_ms)
    pos = interpolate_states(time, states, (pos_ms - boot_ms) / 1000.0, slice(0, 6))
    att = interpolate_states(time, states, (att_ms - boot_ms) / 1000.0, slice(6, 12))
    att[:, :3] = canonical_euler(att[:, :3])
    return VehicleTelemetry(
        position_time_ms=pos_ms,
        position=pos.astype(np.float32),
        attitude_time_ms=att_ms,
        attitude=att.astype(np.float32),
        heartbeat_time_ms=hb_ms,
        boot_ms=boot_ms,
    )


class MessageClock:
    """Send times of one message stream drawn a piece at a time, the same whatever the pieces.

    For an endless stream: a random phase, then each message offset uniformly by up to
    +-jitter/2 of a period (as :func:`message_times_ms`), drawn in message order from this
    clock's own generator, so cutting the stream into chunks of any size gives the same times.
    Times are int64 ms on the stream clock (0 = stream start), strictly increasing, >= 0.
    """

    def __init__(self, rate: float, jitter: float, rng: np.random.Generator) -> None:
        if not rate > 0:
            raise ValueError(f"message rate must be positive, got {rate}")
        if not 0.0 <= jitter < 1.0:
            raise ValueError(f"jitter must be a fraction of a period in [0, 1), got {jitter}")
        self.period, self.jitter, self.rng = 1.0 / rate, jitter, rng
        self._phase = float(rng.uniform(0.0, 1.0))
        self._next = 0  # index of the next message to draw
        self._last = -1  # last ms drawn
        self._pending = np.zeros(0, np.int64)

    def take(self, ms_end: int) -> np.ndarray:
        """The message times before ``ms_end`` not taken yet."""
        while not self._pending.size or self._pending[-1] < ms_end:
            n = max(16, int((ms_end / 1000.0 - self._next * self.period) / self.period) + 2)
            k = self._next + np.arange(n)
            t = (self._phase + k) * self.period + self.rng.uniform(-0.5, 0.5, size=n) * self.jitter * self.period
            ms = np.round(t * 1000.0).astype(np.int64)
            keep = ms > np.maximum.accumulate(np.concatenate(([self._last], ms[:-1])))
            ms = ms[keep]
            self._next += n
            if ms.size:
                self._last = int(ms[-1])
                self._pending = np.concatenate((self._pending, ms))
        i = int(np.searchsorted(self._pending, ms_end, side="left"))
        out, self._pending = self._pending[:i], self._pending[i:]
        return out


def chunk_telemetry(
    time: np.ndarray, states: np.ndarray, clocks: tuple[MessageClock, MessageClock, MessageClock], boot_ms: int,
) -> VehicleTelemetry:
    """One chunk of a streamed vehicle's messages: those before ``time[-1]`` not sent yet.

    ``time`` (T,) is stream time in s (its first sample the last one of the previous chunk) and
    ``states`` (T, 12) the trajectory there; ``clocks`` the position, attitude and heartbeat clocks.
    ``time_boot_ms`` is stream ms + ``boot_ms``; values as in :func:`vehicle_telemetry`.
    """
    end = int(round(float(time[-1]) * 1000.0))
    pos_ms, att_ms, hb_ms = (c.take(end) for c in clocks)
    pos = interpolate_states(time, states, pos_ms / 1000.0, slice(0, 6))
    att = interpolate_states(time, states, att_ms / 1000.0, slice(6, 12))
    if att.size:
        att[:, :3] = canonical_euler(att[:, :3])
    return VehicleTelemetry(
        position_time_ms=pos_ms + boot_ms, position=pos.astype(np.float32),
        attitude_time_ms=att_ms + boot_ms, attitude=att.astype(np.float32),
        heartbeat_time_ms=hb_ms + boot_ms, boot_ms=boot_ms,
    )
