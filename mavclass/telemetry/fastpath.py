"""Simulated trajectories -> Tracks as MAVLink would carry them, without encoding a single byte.

Training needs tens of thousands of flights through the same window builder
as live data. Encoding them to MAVLink and parsing them back costs ~20 µs per
message for nothing: :func:`sim.mavlink.schedule.vehicle_telemetry` already
gives what the packets would carry (message times at the chosen rates with
jitter, integer-millisecond ``time_boot_ms``, float32 fields, yaw wrapped),
so this module only adds packet loss and builds Tracks with
:meth:`Track.from_arrays` (same checks as packets). A test
(tests/test_telemetry_fastpath.py) shows the windows equal those of the real
encode -> bytes -> decode path.

This is the one mavclass module that imports ``sim`` (training path only).
"""

from __future__ import annotations

import numpy as np

from mavclass.telemetry.track import FILE_CAPACITY, Track
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.telemetry.windows import build_windows


def _mav_type(airframe: str) -> int | None:
    try:
        from sim.airframes import MAV_TYPES
    except ImportError:
        return None
    return MAV_TYPES.get(airframe)


def tracks_from_batch(
    batch,
    position_rate: float = 25.0,
    attitude_rate: float = 25.0,
    loss: float = 0.0,
    jitter: float = 0.1,
    rng: np.random.Generator | None = None,
    boot_ms: int | None = None,
    first_sysid: int = 1,
    telemetry_world: str = "default",
) -> list[Track]:
    """One Track per trajectory of a ``sim.trajectory.TrajectoryBatch``, keyed (first_sysid + i, 1).

    ``loss`` is the probability that each LOCAL_POSITION_NED / ATTITUDE packet
    is lost (independently). Random draws, in order: for each trajectory its
    telemetry schedule (``vehicle_telemetry(..., rng)``), then, only if
    ``loss > 0``, its loss masks; so with ``loss=0`` and the same ``rng`` the
    schedule equals what the MAVLink emitter would send.

    ``telemetry_world="autopilot"`` sends each trajectory through its own per-flight draw of
    :mod:`sim.mavlink.autopilot_world` (estimator, baro, AHRS, hold, its own ATTITUDE and
    LOCAL_POSITION_NED rates and jitter: ``position_rate``, ``attitude_rate`` and ``jitter`` are
    then not used); the draw comes first from ``rng``, then its telemetry, then the loss masks.
    """
    from sim.mavlink.autopilot_world import TELEMETRY_WORLDS, autopilot_telemetry, draw_world
    from sim.mavlink.schedule import vehicle_telemetry

    if not 0.0 <= loss < 1.0:
        raise ValueError(f"loss must be in [0, 1), got {loss}")
    if telemetry_world not in TELEMETRY_WORLDS:
        raise ValueError(f"telemetry world must be one of {', '.join(TELEMETRY_WORLDS)}, got {telemetry_world!r}")
    rng = np.random.default_rng() if rng is None else rng
    mav_type = _mav_type(batch.airframe)
    tracks = []
    for i in range(len(batch)):
        if telemetry_world == "autopilot":
            tel = autopilot_telemetry(batch.time, batch.states[i], draw_world(rng), rng, boot_ms)
        else:
            tel = vehicle_telemetry(batch.time, batch.states[i], position_rate, attitude_rate, jitter, rng, boot_ms)
        pt, pv, at, av = tel.position_time_ms, tel.position, tel.attitude_time_ms, tel.attitude
        if loss > 0:
            kp = rng.random(pt.shape[0]) >= loss
            ka = rng.random(at.shape[0]) >= loss
            pt, pv, at, av = pt[kp], pv[kp], at[ka], av[ka]
        tracks.append(Track.from_arrays(
            pt, pv, at, av, key=(first_sysid + i, 1), mav_type=mav_type, capacity=FILE_CAPACITY,
            source=f"sim:{batch.airframe}:{i}:{batch.scenarios[i]}"))
    return tracks


def windows_from_batch(
    batch,
    position_rate: float = 25.0,
    attitude_rate: float = 25.0,
    loss: float = 0.0,
    jitter: float = 0.1,
    rng: np.random.Generator | None = None,
    seconds: float = 10.0,
    rate: float = 25.0,
    hop: float | None = None,
    max_gap: float = 1.0,
    boot_ms: int | None = None,
    savgol_seconds: float | None = None,
    telemetry_world: str = "default",
) -> WindowBatch:
    """Windows of every trajectory, through the same builder as live and file data (training).

    Telemetry starts at a random phase of its period, so a trajectory of T s
    yields a common span slightly shorter than T: ask for windows a little
    shorter than the trajectories (e.g. 9.5 s of 10 s flights), or fly longer.
    ``source`` of each window is ``sim:<airframe>:<trajectory index>:<scenario>``
    (split train / test by trajectory with it). ``telemetry_world``: see :func:`tracks_from_batch`.
    """
    tracks = tracks_from_batch(batch, position_rate, attitude_rate, loss, jitter, rng, boot_ms,
                               telemetry_world=telemetry_world)
    batches = [build_windows(t, seconds, rate, hop, max_gap, savgol_seconds) for t in tracks]
    batches = [b for b in batches if len(b)]
    if not batches:
        size = int(round(seconds * rate))
        return WindowBatch(np.zeros((0, size, 12)), np.zeros((0, size, 12)), rate, np.zeros(0), np.zeros(0), [])
    return WindowBatch.concat(batches)
