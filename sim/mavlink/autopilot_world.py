"""A telemetry world that looks like real autopilot output: estimator, baro, AHRS, log/stream rates.

The default telemetry world (:func:`sim.mavlink.schedule.vehicle_telemetry`) sends the simulated
truth at jittered times. Real LOCAL_POSITION_NED / ATTITUDE come out of an estimator, and a
derivative-based classifier sees what that estimator does. :func:`autopilot_telemetry` models it,
with every parameter drawn per flight (:func:`draw_world`) from the ranges of
:class:`AutopilotRanges`:

- GPS fusion: an EKF fuses GPS position / velocity at the receiver rate (ArduPilot ``GPS_RATE_MS``
  default 200 ms = 5 Hz, 100 ms = 10 Hz for current receivers: 5-10 Hz). Between fusions the
  estimate follows the IMU-propagated truth with a velocity random walk (accelerometer noise,
  drawn below the EKF's assumed process noise ``EK3_ACC_P_NSE`` = 0.35 m/s^2 for copters); at each
  fusion it steps toward the measurement by a gain. The measurement is the truth ``lag`` s earlier:
  ``EK2_GPS_DELAY`` / ``GPS_DELAY_MS`` default 220 ms, 120 ms measured (ardupilot issue 2850), and
  PX4's ``EKF2_GPS_DELAY`` (the EKF runs on a delayed fusion horizon; its output predictor,
  ``EKF2_TAU_VEL`` / ``EKF2_TAU_POS``, leaves a part of it): lag 0.1-0.3 s. GPS noise below the
  EKF's assumed measurement noise (``EK3_POSNE_M_NSE`` 0.5 m, ``EK3_VELNE_M_NSE`` 0.3 m/s,
  ``EK3_VELD_M_NSE`` 0.5 m/s; PX4 ``EKF2_GPS_P_NOISE`` / ``EKF2_GPS_V_NOISE``).
- Barometric height: the vertical position is fused from the barometer (noise 0.1-0.5 m, well
  below ``EK3_ALT_M_NSE`` = 2 m and PX4's ``EKF2_BARO_NOISE`` = 3.5 m, which are deliberately
  conservative) with a slow random-walk drift of 0.5-3 m over 10 minutes (DESIGN.md: "barometric
  height drifts by a metre or more over minutes").
- AHRS attitude: white vibration noise of 0.1-1 deg on roll, pitch and yaw, a constant
  level-calibration bias of 0-1.5 deg on roll and pitch (AHRS_TRIM_X / _Y, set by a level
  calibration), gyro noise on the body rates (below ``EK3_GYRO_P_NSE`` = 0.015 rad/s).
- Rates as autopilots log and stream them, drawn independently: ATTITUDE 4-50 Hz,
  LOCAL_POSITION_NED 2-25 Hz (ArduPilot ``SRx_EXTRA1`` / ``SRx_POSITION`` stream groups; DataFlash
  ATT at 10-50 Hz, XKF1/NKF1 at 10-25 Hz).
- Sample-and-hold: a share 0-30% of messages repeat the previous message's value (a stream sent
  faster than the estimate it carries is updated), and the scheduler's timestamp jitter
  (5-50% of a period) and integer-ms ``time_boot_ms``.

- The airframe's own wobble (:mod:`sim.mavlink.wobble`): 0-3 deg of 0.5-5 Hz attitude motion per
  flight, with its body rates and the thrust turning with it. Real multirotor windows carry about
  9x the simulated angular-acceleration residual in that band (docs/experiments.md); 1 deg gives
  the dev set's pooled mean, 3 deg the largest real losses issue 19 reported.

Every range is a field of :class:`AutopilotRanges`; none comes from any one log file.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sim.mavlink.schedule import VehicleTelemetry, vehicle_telemetry, wrap_pi
from sim.mavlink.wobble import add_wobble

TELEMETRY_WORLDS = ("default", "autopilot")
DEG = np.pi / 180.0


@dataclass(frozen=True)
class AutopilotRanges:
    """(lo, hi) of each per-flight draw; rates log-uniform, the rest uniform. Sources: module docstring."""

    gps_rate: tuple[float, float] = (5.0, 10.0)  # Hz, GPS fusions
    gps_lag: tuple[float, float] = (0.1, 0.3)  # s, GPS measurement delay not compensated
    gain: tuple[float, float] = (0.1, 0.4)  # share of the innovation taken at each fusion
    gps_pos_noise: tuple[float, float] = (0.05, 0.5)  # m, horizontal GPS position noise (sd)
    gps_vel_noise: tuple[float, float] = (0.03, 0.3)  # m/s, GPS velocity noise (sd)
    accel_noise: tuple[float, float] = (0.02, 0.3)  # m/s^2/sqrt(Hz), velocity random walk between fusions
    baro_noise: tuple[float, float] = (0.1, 0.5)  # m, barometric height noise (sd)
    baro_drift: tuple[float, float] = (0.5, 3.0)  # m, sd of the baro random walk after 10 minutes
    vibration: tuple[float, float] = (0.1, 1.0)  # deg, attitude noise (sd)
    level_bias: tuple[float, float] = (0.0, 1.5)  # deg, |roll| and |pitch| calibration bias
    gyro_noise: tuple[float, float] = (0.002, 0.015)  # rad/s, body-rate noise (sd)
    attitude_rate: tuple[float, float] = (4.0, 50.0)  # Hz, ATTITUDE
    position_rate: tuple[float, float] = (2.0, 25.0)  # Hz, LOCAL_POSITION_NED
    hold_share: tuple[float, float] = (0.0, 0.3)  # share of messages repeating the previous value
    jitter: tuple[float, float] = (0.05, 0.5)  # fraction of a period
    wobble: tuple[float, float] = (0.0, 3.0)  # deg, sd of the 0.5-5 Hz airframe motion (sim.mavlink.wobble)


BARO_DRIFT_SECONDS = 600.0  # the baro_drift range is the drift's sd after this long


@dataclass(frozen=True)
class AutopilotWorld:
    """One flight's draw of :class:`AutopilotRanges` (roll and pitch biases signed, in deg)."""

    gps_rate: float
    gps_lag: float
    gain: float
    gps_pos_noise: float
    gps_vel_noise: float
    accel_noise: float
    baro_noise: float
    baro_drift: float
    vibration: float
    roll_bias: float
    pitch_bias: float
    gyro_noise: float
    attitude_rate: float
    position_rate: float
    hold_share: float
    jitter: float
    wobble: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def _log_uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if hi > lo else float(lo)


def draw_world(rng: np.random.Generator, ranges: AutopilotRanges | None = None) -> AutopilotWorld:
    """One flight's autopilot world, drawn from ``ranges`` (default :class:`AutopilotRanges`)."""
    r = ranges or AutopilotRanges()
    u = lambda key: _uniform(rng, getattr(r, key))  # noqa: E731
    sign = lambda: float(rng.choice((-1.0, 1.0)))  # noqa: E731
    return AutopilotWorld(
        gps_rate=_log_uniform(rng, r.gps_rate), gps_lag=u("gps_lag"), gain=u("gain"),
        gps_pos_noise=u("gps_pos_noise"), gps_vel_noise=u("gps_vel_noise"), accel_noise=u("accel_noise"),
        baro_noise=u("baro_noise"), baro_drift=u("baro_drift"), vibration=u("vibration"),
        roll_bias=sign() * u("level_bias"), pitch_bias=sign() * u("level_bias"), gyro_noise=u("gyro_noise"),
        attitude_rate=_log_uniform(rng, r.attitude_rate), position_rate=_log_uniform(rng, r.position_rate),
        hold_share=u("hold_share"), jitter=u("jitter"),
        **({"wobble": u("wobble")} if r.wobble[1] > 0 else {}),  # drawn last: the other draws keep their seeds
    )


def fusion_indices(time: np.ndarray, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Grid indices of the GPS fusions: every 1/rate s from a random phase (first grid sample at or after)."""
    period = 1.0 / rate
    t = time[0] + (rng.uniform(0.0, 1.0) + np.arange(int((time[-1] - time[0]) * rate) + 1)) * period
    t = t[t <= time[-1]]
    return np.unique(np.searchsorted(time, t - 1e-9, side="left"))


def _delayed(time: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Columns of ``x`` (T, k) at times ``t`` (clamped to the trajectory), linearly interpolated."""
    t = np.clip(t, time[0], time[-1])
    return np.stack([np.interp(t, time, x[:, j]) for j in range(x.shape[1])], axis=1)


def estimator_error(time: np.ndarray, states: np.ndarray, world: AutopilotWorld, rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position and velocity estimate errors (T, 3) on the trajectory grid, and the fusion indices.

    Between fusions the error follows a velocity random walk (the IMU propagates the truth with
    noise) and its integral; at each fusion the estimate steps toward the measurement by
    ``world.gain``: horizontal position and all velocity from a GPS fix ``gps_lag`` s old, vertical
    position from the barometer (noise and random-walk drift, no lag).
    """
    time = np.asarray(time, dtype=np.float64)
    n = time.size
    dt = np.diff(time, prepend=time[0])
    fuse = fusion_indices(time, world.gps_rate, rng)
    dv = rng.normal(0.0, 1.0, (n, 3)) * world.accel_noise * np.sqrt(dt)[:, None]
    sigma_drift = world.baro_drift / np.sqrt(BARO_DRIFT_SECONDS)
    drift = np.cumsum(rng.normal(0.0, 1.0, n) * sigma_drift * np.sqrt(dt))
    gps_t = time[fuse] - world.gps_lag
    pos_truth = np.asarray(states[:, 0:3], dtype=np.float64)
    vel_truth = np.asarray(states[:, 3:6], dtype=np.float64)
    meas_p = _delayed(time, pos_truth, gps_t)
    meas_p[:, :2] += rng.normal(0.0, world.gps_pos_noise, (fuse.size, 2))
    meas_p[:, 2] = pos_truth[fuse, 2] + drift[fuse] + rng.normal(0.0, world.baro_noise, fuse.size)
    meas_v = _delayed(time, vel_truth, gps_t) + rng.normal(0.0, world.gps_vel_noise, (fuse.size, 3))
    ep, ev = np.zeros((n, 3)), np.zeros((n, 3))
    pp, pv = np.zeros(3), np.zeros(3)  # the error at the previous sample
    bounds = np.concatenate(([0], fuse, [n]))
    for k in range(bounds.size - 1):
        a, b = int(bounds[k]), int(bounds[k + 1])
        if b <= a:
            continue
        v = pv + np.cumsum(dv[a:b], axis=0)
        p = pp + np.cumsum(v * dt[a:b, None], axis=0)
        if k > 0:  # sample a is fusion k - 1: step toward the measurement, later samples carry the step
            step_v = world.gain * (meas_v[k - 1] - vel_truth[a] - v[0])
            step_p = world.gain * (meas_p[k - 1] - pos_truth[a] - p[0])
            v = v + step_v
            p = p + step_p + step_v * (np.cumsum(dt[a:b]) - dt[a])[:, None]
        ev[a:b], ep[a:b] = v, p
        pv, pp = v[-1], p[-1]
    return ep, ev, fuse


def hold_repeats(values: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """``values`` (n, k) with a ``share`` of rows repeating the previous row (runs hold the last fresh one)."""
    if share <= 0 or values.shape[0] < 2:
        return values
    held = rng.random(values.shape[0]) < share
    held[0] = False
    fresh = np.where(~held, np.arange(values.shape[0]), 0)
    return values[np.maximum.accumulate(fresh)]


def autopilot_telemetry(time: np.ndarray, states: np.ndarray, world: AutopilotWorld,
                        rng: np.random.Generator, boot_ms: int | None = None) -> VehicleTelemetry:
    """What an autopilot with ``world``'s estimator, sensors and rates sends while flying ``states``.

    Random draws, in order: the estimator (:func:`estimator_error`), the message schedule
    (:func:`sim.mavlink.schedule.vehicle_telemetry` at the world's rates and jitter), the attitude
    and gyro noise, the held rows of each stream.
    """
    time = np.asarray(time, dtype=np.float64)
    est = np.array(states, dtype=np.float64)
    if world.wobble > 0:  # the airframe's own motion first: the estimator and the AHRS see it
        est = add_wobble(time, est, world.wobble, rng)
    ep, ev, _ = estimator_error(time, est, world, rng)
    est[:, 0:3] += ep
    est[:, 3:6] += ev
    est[:, 6] += world.roll_bias * DEG
    est[:, 7] += world.pitch_bias * DEG
    tel = vehicle_telemetry(time, est, world.position_rate, world.attitude_rate, world.jitter, rng, boot_ms)
    att = tel.attitude.astype(np.float64)
    att[:, 0:3] += rng.normal(0.0, world.vibration * DEG, (att.shape[0], 3))
    att[:, 3:6] += rng.normal(0.0, world.gyro_noise, (att.shape[0], 3))
    att[:, 0] = wrap_pi(att[:, 0])
    att[:, 1] = np.clip(att[:, 1], -np.pi / 2, np.pi / 2)
    att[:, 2] = wrap_pi(att[:, 2])
    pos = hold_repeats(tel.position.astype(np.float64), world.hold_share, rng)
    att = hold_repeats(att, world.hold_share, rng)
    return VehicleTelemetry(tel.position_time_ms, pos.astype(np.float32), tel.attitude_time_ms,
                            att.astype(np.float32), tel.heartbeat_time_ms, tel.boot_ms)
