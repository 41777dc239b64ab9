"""The validity gate (mavclass.verdicts.validity) end to end: one small crafted .tlog per gate reason, labelled
with the shipped model through ``mavclass.labelling.fleet.label_file``; every window must be gated with the
right named reason and the vehicle called invalid, while a smooth armed flight is not gated."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.labelling.fleet import label_file
from mavclass.verdicts.validity import (
    BENCH,
    IMPLAUSIBLE,
    NO_POSITION,
    NOT_ARMED,
    ON_GROUND,
    SPARSE,
    reason_code,
)

SECONDS = 25.0
ARMED = 128 | 1  # MAV_MODE_FLAG_SAFETY_ARMED | custom mode enabled
DISARMED = 1
LAT0, LON0, ALT0 = 47.3977, 8.5456, 488.0  # degrees, m AMSL


def smooth_flight(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) position/velocity NED and (N, 6) attitude/rates of an armed vehicle circling at 6 m/s."""
    r, w = 30.0, 0.2
    n, e = r * np.cos(w * t), r * np.sin(w * t)
    vn, ve = -r * w * np.sin(w * t), r * w * np.cos(w * t)
    d = -20.0 - 2.0 * np.sin(0.3 * t)
    vd = -0.6 * np.cos(0.3 * t)
    roll = 0.12 + 0.05 * np.sin(1.3 * t)
    pitch = 0.05 * np.sin(0.7 * t)
    yaw = np.mod(w * t + math.pi / 2 + math.pi, 2 * math.pi) - math.pi
    att = np.column_stack([roll, pitch, yaw, 0.065 * np.cos(1.3 * t), 0.035 * np.cos(0.7 * t), np.full_like(t, w)])
    return np.column_stack([n, e, d, vn, ve, vd]), att


def write_log(path: Path, motion: Callable = smooth_flight, rate: float = 20.0, base_mode: int = ARMED,
              landed_state: int | None = None, global_only: bool = False, gps_fix: int | None = None,
              seconds: float = SECONDS, mav_type: int = mavlink2.MAV_TYPE_QUADROTOR) -> Path:
    """A one-vehicle .tlog (ArduPilot quadrotor): HEARTBEAT at 1 Hz, position and attitude at ``rate``,
    optional EXTENDED_SYS_STATE / GPS_RAW_INT at 1 Hz; records = 8-byte big-endian µs stamp + packet."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    t = np.arange(1.0, 1.0 + seconds, 1.0 / rate)
    pos, att = motion(t)
    records: list[tuple[float, int, bytes]] = []  # (time s, order, packet)
    for ti, p, a in zip(t, pos, att, strict=True):
        ms = int(round(ti * 1000))
        if global_only:
            lat = LAT0 + p[0] / 6_371_000.0 * 180 / math.pi
            lon = LON0 + p[1] / (6_371_000.0 * math.cos(math.radians(LAT0))) * 180 / math.pi
            pkt = mav.global_position_int_encode(ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                 int(round((ALT0 - p[2]) * 1000)), int(round(-p[2] * 1000)),
                                                 int(round(p[3] * 100)), int(round(p[4] * 100)),
                                                 int(round(p[5] * 100)), 0)
        else:
            pkt = mav.local_position_ned_encode(ms, *map(float, p))
        records.append((ti, 1, pkt.pack(mav)))
        records.append((ti + 0.002, 2, mav.attitude_encode(ms + 2, *map(float, a)).pack(mav)))
    for s in np.arange(1.0, 1.0 + seconds, 1.0):
        records.append((s + 0.01, 0, mav.heartbeat_encode(mav_type, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                          base_mode, 3, mavlink2.MAV_STATE_ACTIVE, 3).pack(mav)))
        if landed_state is not None:
            records.append((s + 0.02, 0, mav.extended_sys_state_encode(0, landed_state).pack(mav)))
        if gps_fix is not None:
            records.append((s + 0.03, 0, mav.gps_raw_int_encode(int(s * 1e6), gps_fix, int(LAT0 * 1e7), int(LON0 * 1e7),
                                                                int(ALT0 * 1000), 9999, 9999, 0, 0, 0).pack(mav)))
    records.sort(key=lambda r: (r[0], r[1]))
    with open(path, "wb") as f:
        for ts, _, pkt in records:
            f.write(struct.pack(">Q", int(1_700_000_000_000_000 + ts * 1e6)) + pkt)
    return path


def at_rest_upside_down(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = np.zeros((len(t), 6))
    pos[:, 2] = -0.2
    att = np.zeros((len(t), 6))
    att[:, 0] = math.radians(170.0)
    return pos, att


def frozen_position(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, att = smooth_flight(t)
    return np.zeros((len(t), 6)), att


def too_fast(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos, att = smooth_flight(t)
    pos[:, 0] = 300.0 * t
    pos[:, 3] = 300.0
    return pos, att


def jumping(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position jumps 50 m every 3 s while the velocity says the vehicle stands still."""
    pos, att = smooth_flight(t)
    pos[:, 0:2] = 0.0
    pos[:, 0] = 50.0 * np.floor(t / 3.0)
    pos[:, 2] = -20.0
    pos[:, 3:6] = 0.0
    return pos, att


def _label(path: Path) -> tuple[dict, list[dict]]:
    res = label_file(path)
    assert len(res.rows) == 1, res.rows
    row = res.rows[0]
    assert row["error"] is None, row
    return row, res.timeline


CASES = {
    "disarmed": (dict(base_mode=DISARMED), NOT_ARMED),
    "landed": (dict(landed_state=mavlink2.MAV_LANDED_STATE_ON_GROUND), ON_GROUND),
    "upside_down_at_rest": (dict(motion=at_rest_upside_down), BENCH),
    "frozen_position": (dict(motion=frozen_position), NO_POSITION),
    "300_m_per_s": (dict(motion=too_fast), IMPLAUSIBLE),
    "position_jumps": (dict(motion=jumping), IMPLAUSIBLE),
    "1_hz": (dict(rate=1.0), SPARSE),
    "global_without_3d_fix": (dict(global_only=True, gps_fix=1), NO_POSITION),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_gate_reason_on_a_crafted_log(tmp_path, case):
    kwargs, reason = CASES[case]
    row, timeline = _label(write_log(tmp_path / f"{case}.tlog", **kwargs))
    assert row["label"] == "invalid", row
    assert row["reason"] and row["reason"].startswith(reason), row["reason"]
    assert not row["mismatch"] and math.isnan(row["confidence"])
    assert len(timeline) >= 2
    assert all(w["label"] == "invalid" for w in timeline), [w["label"] for w in timeline]
    assert all(w["reason"].startswith(reason + ":") for w in timeline), [w["reason"] for w in timeline]
    assert {reason_code(w["reason"]) for w in timeline} == {reason}


def test_a_smooth_armed_flight_is_not_gated(tmp_path):
    row, timeline = _label(write_log(tmp_path / "control.tlog"))
    assert len(timeline) >= 3
    assert all(w["label"] != "invalid" for w in timeline), [(w["label"], w["reason"]) for w in timeline]
    assert row["label"] != "invalid" and row["share_invalid"] == 0.0, row


def test_the_control_flight_from_global_position_with_a_3d_fix_is_not_gated(tmp_path):
    """The GPS case above fails for its fix alone: the same flight with fix type 3 passes."""
    row, timeline = _label(write_log(tmp_path / "global3d.tlog", global_only=True, gps_fix=3))
    assert timeline and all(w["label"] != "invalid" for w in timeline), [(w["label"], w["reason"]) for w in timeline]


# --- armed but not flying (issue 19 item 4) ------------------------------------------------------


def parked_with_drift(attitude_deg: tuple[float, float], climb_to: float = 0.0, climb_s: float = 0.0):
    """Motion of a vehicle standing armed: barometric height drifting 1.5 m over the log, GPS
    position wandering 0.4 m, attitude with 0.1 deg of vibration noise (``attitude_deg`` = its
    resting roll, pitch); with ``climb_to`` it first climbs there in ``climb_s`` and hovers as still."""

    def motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng(5)
        span = t[-1] - t[0]
        drift = 1.5 * (t - t[0]) / span
        n, e = 0.4 * np.sin(0.05 * t), 0.4 * np.cos(0.07 * t)
        climb = np.clip((t - t[0]) / climb_s, 0.0, 1.0) * climb_to if climb_s else np.zeros_like(t)
        d = -drift - climb
        smooth = np.column_stack([n, e, d])
        vel = np.gradient(smooth, t, axis=0) + 0.03 * rng.standard_normal((len(t), 3))  # the estimator's velocity
        smooth[:, 2] += 0.05 * rng.standard_normal(len(t))  # barometric noise on the height
        att = np.zeros((len(t), 6))
        att[:, 0:2] = np.radians(attitude_deg) + np.radians(0.1) * rng.standard_normal((len(t), 2))
        att[:, 2] = 0.3 + np.radians(0.1) * rng.standard_normal(len(t))
        att[:, 3:6] = 0.004 * rng.standard_normal((len(t), 3))
        return np.column_stack([smooth, vel]), att

    return motion


PARKED = {  # MAV_TYPE, resting roll and pitch (deg)
    "fixed-wing": (mavlink2.MAV_TYPE_FIXED_WING, (0.5, 4.0)),
    "quadcopter": (mavlink2.MAV_TYPE_QUADROTOR, (0.3, -0.5)),
    "helicopter": (mavlink2.MAV_TYPE_HELICOPTER, (2.5, 0.5)),
}


@pytest.mark.parametrize("kind", list(PARKED))
def test_armed_and_parked_with_barometric_drift_is_on_the_ground(tmp_path, kind):
    """Armed (every heartbeat says so), no land detector, height drifting 1.5 m: every judged
    window is on the ground, the vehicle gets no class and no MISMATCH."""
    mav_type, attitude = PARKED[kind]
    row, timeline = _label(write_log(tmp_path / f"parked-{kind}.tlog", motion=parked_with_drift(attitude),
                                     seconds=90.0, mav_type=mav_type))
    assert row["label"] == "invalid" and row["reason"].startswith(ON_GROUND), row
    assert not row["mismatch"]
    assert all(w["label"] in ("invalid", "ambiguous") for w in timeline), timeline


def test_a_still_hover_is_evidence_once_shown_airborne(tmp_path):
    """The same stillness 12 m above where the vehicle took off is flight; so is a still window
    the land detector reports in the air."""
    row, timeline = _label(write_log(tmp_path / "hover.tlog", motion=parked_with_drift((0.3, -0.5), 12.0, 8.0),
                                     seconds=60.0))
    late = [w for w in timeline if w["t_start"] >= 15.0]
    assert late and not any(str(w["reason"] or "").startswith(ON_GROUND) for w in late), late
    row, timeline = _label(write_log(tmp_path / "hover-in-air.tlog", motion=parked_with_drift((0.3, -0.5)),
                                     seconds=60.0, landed_state=mavlink2.MAV_LANDED_STATE_IN_AIR))
    assert not any(str(w["reason"] or "").startswith(ON_GROUND) for w in timeline), timeline
