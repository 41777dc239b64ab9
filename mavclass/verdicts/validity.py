"""The validity gate: is a window flight data at all, before any class is judged?

Real logs are full of data that is not flight: vehicles disarmed on the
ground or carried about, estimators that have not converged (velocities of
hundreds of m/s), a vehicle upside down on the bench, positions stuck while
the attitude moves, GPS glitches, telemetry too sparse to differentiate. A
classifier asked about such a window answers anyway, and confidently; the
gate names why the window is not judged instead. One reason per window, the
first that applies in :data:`REASONS` order; ``""`` means valid.

Sources: the window's own states and derivatives (always), the Track's raw
sample times (sparse telemetry) and what the vehicle reported about itself
(``Track.status``: armed, landed, GPS fix, estimator health) when given.
Thresholds are physical limits of the three classes (multirotors, helicopters,
fixed-wing UAVs), not fits to any log; the one measured floor (telemetry rate)
comes from ``mavclass evaluate --telemetry-rate`` on simulated flights (docs/verdicts.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mavclass.telemetry.motion import GROUND_ATTITUDE_SD, GROUND_CLIMB, GROUND_HEIGHT, GROUND_SPEED
from mavclass.telemetry.state import PITCH, POSITION, RATES, ROLL, VELOCITY

NOT_ARMED = "not armed"
ON_GROUND = "on the ground"
BENCH = "handled on the bench"
NO_POSITION = "no position estimate"
IMPLAUSIBLE = "implausible states"
SPARSE = "telemetry too sparse"
REASONS = (NOT_ARMED, ON_GROUND, BENCH, NO_POSITION, IMPLAUSIBLE, SPARSE)

# Position sources derived from a GPS alone: without a 3D fix they are no position at all.
GPS_POSITION_SOURCES = frozenset({"GLOBAL_POSITION_INT", "GPS", "POS", "vehicle_global_position"})


@dataclass(frozen=True)
class GateLimits:
    """Physical limits; a window beyond any of them is not flight of a UAV of these classes."""

    max_horizontal_speed: float = 80.0  # m/s: fast fixed-wing UAVs dash at 40-60 m/s
    max_vertical_speed: float = 40.0  # m/s: a steep fixed-wing dive; multirotors descend at <= 5
    max_acceleration: float = 60.0  # m/s^2 (~6 g): beyond it, a GPS glitch or a diverged estimator
    max_bench_tilt_deg: float = 80.0  # ArduCopter's hard lean limit; beyond it while slow: handled, not flown
    bench_speed: float = 3.0  # m/s: below this a vehicle past the tilt limit is not flying
    flat_position: float = 1e-3  # m (and m/s): position and velocity this flat are not an estimate
    moving_attitude: float = 0.02  # rad/s: the attitude moves while the position stays flat
    integration_slack: float = 10.0  # m: position may stray this far from the integrated velocity
    integration_share: float = 0.3  # ... plus this share of the path flown
    # a vehicle resting on its gear (mavclass.telemetry.motion: GROUND_HEIGHT and the rest, why)
    ground_height: float = GROUND_HEIGHT  # m above the lowest point seen
    ground_height_airborne: float = 0.5  # m: the same while the land detector says airborne
    ground_attitude_sd: float = GROUND_ATTITUDE_SD  # deg
    ground_speed: float = GROUND_SPEED  # m/s
    ground_climb: float = GROUND_CLIMB  # m/s
    min_rate: float = 2.0  # Hz: telemetry floor for derivative estimates (docs/verdicts.md)


DEFAULT_LIMITS = GateLimits()


def _share(track, t0_ms: float, t1_ms: float, name: str, value: float) -> float:
    """Share of the span the vehicle reported ``name`` = ``value``; nan when it cannot say (time
    before its first report of ``name`` is unknown, not the value)."""
    status = getattr(track, "status", None)
    try:
        return float(status.share_between(name, t0_ms, t1_ms, value)) if status is not None else float("nan")
    except Exception:  # noqa: BLE001 - a status that cannot answer says nothing
        return float("nan")


def _reported(track, t0_ms: float, t1_ms: float, name: str, value: float, reason: str) -> str:
    """``reason`` when the vehicle reported ``name`` = ``value`` for at least half the window, else ""."""
    share = _share(track, t0_ms, t1_ms, name, value)
    return reason.format(share=share) if share >= 0.5 else ""


def _status_reason(track, t0_ms: float, t1_ms: float) -> str:
    """Why the vehicle's own reports say this span is not flight ("" when they do not say so)."""
    return (_reported(track, t0_ms, t1_ms, "armed", 0.0,
                      NOT_ARMED + ": the vehicle reports disarmed for {share:.0%} of the window")
            or _reported(track, t0_ms, t1_ms, "landed", 1.0,
                         ON_GROUND + ": the vehicle reports itself landed for {share:.0%} of the window"))


def reported_airborne(track, t0_ms: float, t1_ms: float) -> bool:
    """True when the vehicle's land detector (EXTENDED_SYS_STATE, DataFlash EV / STAT, PX4's
    vehicle_land_detected) says it is in the air for at least half of the span."""
    return _share(track, t0_ms, t1_ms, "landed", 0.0) >= 0.5


def ground_seen(track) -> bool | None:
    """True when the vehicle was seen on the ground (reported disarmed or landed at some time);
    None when it reports neither (its data alone must tell); False for a vehicle armed and never
    landed in all we have (a listener that joined it in flight, a log that starts airborne)."""
    status = getattr(track, "status", None)
    if status is None:
        return None
    try:
        if not (status.known("armed") or status.known("landed")):
            return None
        return bool((status.changes("armed")[1] == 0).any() or (status.changes("landed")[1] == 1).any())
    except Exception:  # noqa: BLE001 - a status that cannot answer says nothing
        return None


def _position_status_reason(track, t0_ms: float, t1_ms: float) -> str:
    reason = _reported(track, t0_ms, t1_ms, "position_ok", 0.0,
                       NO_POSITION + ": the estimator reports no valid or trusted position for {share:.0%} of the window")
    status = getattr(track, "status", None)
    if reason or status is None:
        return reason
    if getattr(track, "position_source", "") in GPS_POSITION_SOURCES:
        try:
            fixes = status.values_between("gps_fix", t0_ms, t1_ms)
        except Exception:  # noqa: BLE001
            fixes = np.zeros(0)
        if len(fixes) and float(np.max(fixes)) < 3:
            return f"{NO_POSITION}: GPS fix below 3D (fix type {int(np.max(fixes))}) under a GPS-derived position"
    return ""


def _tilt_deg(states: np.ndarray) -> np.ndarray:
    roll, pitch = states[:, ROLL], states[:, PITCH]
    return np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0)))


def _data_reason(states: np.ndarray, derivs: np.ndarray, rate: float, limits: GateLimits,
                 ground_down: float | None, ground_seen: bool | None = None) -> str:
    """Why a window's own data cannot be flight ("" when nothing is wrong with it)."""
    pos, vel = states[:, POSITION], states[:, VELOCITY]
    hspeed = np.hypot(vel[:, 0], vel[:, 1])
    speed = np.linalg.norm(vel, axis=1)
    if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
        return f"{IMPLAUSIBLE}: non-finite position or velocity"
    tilt = _tilt_deg(states)
    if np.nanmax(tilt) > limits.max_bench_tilt_deg and np.nanmax(speed) < limits.bench_speed:
        return (f"{BENCH}: tilted {np.nanmax(tilt):.0f} deg (beyond any class's flight envelope) "
                f"at {np.nanmax(speed):.1f} m/s")
    rates = states[:, RATES]
    if (np.ptp(pos, axis=0).max() < limits.flat_position and np.abs(vel).max() < limits.flat_position
            and np.nanmax(np.linalg.norm(rates, axis=1)) > limits.moving_attitude):
        return f"{NO_POSITION}: position and velocity flat while the attitude moves"
    if hspeed.max() > limits.max_horizontal_speed:
        return f"{IMPLAUSIBLE}: horizontal speed {hspeed.max():.0f} m/s (no aircraft of these classes flies it)"
    if np.abs(vel[:, 2]).max() > limits.max_vertical_speed:
        return f"{IMPLAUSIBLE}: vertical speed {np.abs(vel[:, 2]).max():.0f} m/s"
    accel = np.linalg.norm(derivs[:, VELOCITY], axis=1)
    if np.nanmax(accel) > limits.max_acceleration:
        return f"{IMPLAUSIBLE}: acceleration {np.nanmax(accel):.0f} m/s^2 (a glitch or a diverged estimator)"
    dt = 1.0 / rate
    travelled = np.sum(0.5 * (vel[1:] + vel[:-1]), axis=0) * dt
    moved = pos[-1] - pos[0]
    stray = float(np.linalg.norm(moved - travelled))
    path = float(np.sum(0.5 * (speed[1:] + speed[:-1])) * dt)
    if stray > limits.integration_slack + limits.integration_share * path:
        return f"{IMPLAUSIBLE}: position strays {stray:.0f} m from the integrated velocity"
    if ground_down is not None and np.isfinite(ground_down):
        height = ground_down - pos[:, 2]  # NED: down is positive
        quiet = ground_seen is not False or bool(np.degrees(np.nanstd(states[:, [ROLL, PITCH]], axis=0)).max()
                                                 < limits.ground_attitude_sd)
        low = height.max() < limits.ground_height and np.abs(vel[:, 2]).max() < limits.ground_climb
        if low and hspeed.max() < limits.ground_speed and quiet:
            return (f"{ON_GROUND}: still (no climb, no ground speed) within {limits.ground_height:g} m of the lowest "
                    "point, and not reported airborne")
        if low and ground_seen is True:  # a take-off or landing roll, a taxi: no height gained, whatever the speed
            return (f"{ON_GROUND}: rolling or taxiing within {limits.ground_height:g} m of the lowest point "
                    "(no climb), and not reported airborne")
    return ""


def _sparse_reason(track, t0_ms: float, t1_ms: float, limits: GateLimits) -> str:
    worst = None
    for name, stream in (("position", getattr(track, "position", None)), ("attitude", getattr(track, "attitude", None))):
        if stream is None:
            continue
        t = stream.time_ms
        n = int(np.searchsorted(t, t1_ms, side="right") - np.searchsorted(t, t0_ms, side="left"))
        hz = n / max((t1_ms - t0_ms) / 1000.0, 1e-9)
        if worst is None or hz < worst[1]:
            worst = (name, hz)
    if worst is not None and worst[1] < limits.min_rate:
        return f"{SPARSE}: {worst[0]} at {worst[1]:.1f} Hz (< {limits.min_rate:g} Hz)"
    return ""


def ground_reference(track) -> float | None:
    """The lowest point (largest NED down) of a track's position stream, or None without samples."""
    pos = getattr(track, "position", None)
    if pos is None or not len(pos):
        return None
    z = np.asarray(pos.values[:, 2], dtype=float)
    z = z[np.isfinite(z)]
    return float(z.max()) if len(z) else None


def gate_windows(windows, track=None, limits: GateLimits = DEFAULT_LIMITS,
                 ground_down: float | None = None) -> list[str]:
    """One reason per window ("" = valid flight data), from the data and, with ``track``, its
    raw sample times and status. ``ground_down``: the lowest point seen (NED down, m) for the
    data-only ground test; by default the track's own lowest point when a track is given.

    Being armed is not being airborne: a plane waits armed on the runway, a copter sits armed
    before take-off, and a still window there looks like a hover; a plane's take-off and
    landing rolls look like a rotorcraft braking. So a window that stays within
    ``ground_height`` of the lowest point without climbing is ``on the ground`` unless the
    vehicle's land detector says it is in the air (then it is trusted). A vehicle never seen on the ground
    (:func:`ground_seen`: a listener joined it in flight) must also rest as still as a vehicle on
    its gear, so a hover at the lowest point seen is not refused."""
    n = len(windows)
    if n == 0:
        return []
    if ground_down is None and track is not None:
        ground_down = ground_reference(track)
    seen = ground_seen(track) if track is not None else None
    out: list[str] = []
    seconds = float(windows.seconds)
    for i in range(n):
        t0 = float(windows.t_start[i]) * 1000.0
        t1 = t0 + seconds * 1000.0
        reason = _status_reason(track, t0, t1) if track is not None else ""
        if not reason:
            lim = limits
            if track is not None and reported_airborne(track, t0, t1):
                # a land detector lags touchdown by seconds (a plane rolls out "flying"): once the
                # ground has been seen, a window at it (drift-free: 0.5 m) is still on the ground
                lim = replace(limits, ground_height=limits.ground_height_airborne) if seen is True else None
            ground = None if lim is None else ground_down
            reason = _data_reason(windows.states[i], windows.derivatives[i], windows.rate, lim or limits, ground, seen)
        if not reason and track is not None:
            reason = _position_status_reason(track, t0, t1) or _sparse_reason(track, t0, t1, limits)
        out.append(reason)
    return out


def reason_code(reason: str) -> str:
    """The named reason of a gate message (its part before the colon), "" for a valid window."""
    return reason.split(":", 1)[0] if reason else ""
