"""Real fleets: every multirotor is the quadcopter class, VTOLs and quadplanes are "vtol", non-aircraft are told
apart, and only an autopilot's heartbeat declares a vehicle (tlog and live)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.declared import (
    aircraft_kind,
    declared_class,
    declared_name,
    firmware_kind,
    is_aircraft,
)
from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.tlog import read_tlog
from mavclass.telemetry.track import Track


@pytest.mark.parametrize("mav_type", [2, 3, 13, 14, 15, 29, 35, 43])
def test_every_multirotor_type_is_the_quadcopter_class(mav_type: int) -> None:
    assert declared_class(mav_type) == "quadcopter"
    assert declared_class(declared_name(mav_type)) == "quadcopter"  # via its name ("hexarotor"...)
    assert is_aircraft(mav_type)


@pytest.mark.parametrize("mav_type", [19, 20, 21, 22, 23, 24, 25, 47])
def test_vtol_types_are_the_vtol_class(mav_type: int) -> None:
    assert declared_class(mav_type) == "vtol" and declared_class(declared_name(mav_type)) == "vtol"


def test_planes_helis_and_frames() -> None:
    assert declared_class(1) == "fixed-wing" and declared_class(4) == "helicopter"
    assert declared_class("fixed-wing") == "fixed-wing" and declared_class("helicopter") == "helicopter"
    for text in ("Frame: HEXA", "Frame: OCTA", "Frame: Y6B", "Frame: TRI", "Frame: OCTAQUAD", "Frame: QUAD/X",
                 "Frame: DODECAHEXA", "Frame: DECA", "ArduCopter V3.1.3"):
        assert declared_class(firmware_kind(text)) == "quadcopter", text
    assert declared_class(firmware_kind("Frame: HELI")) == "helicopter"
    assert declared_class(firmware_kind("ArduPlane V4.2.3")) == "fixed-wing"


def test_aircraft_or_not() -> None:
    for mt in (10, 11, 12, 6, 26, 30, 18, 5, 27, 36):  # rover, boat, submarine, GCS, gimbal, camera, companion...
        assert not is_aircraft(mt) and aircraft_kind(mt) == "not-aircraft" and declared_class(mt) is None
    assert not is_aircraft("submarine") and not is_aircraft("ground-rover")
    for unknown in (0, "generic", None, "mav-type-200", "something-else"):
        assert is_aircraft(unknown) and aircraft_kind(unknown) == "unknown" and declared_class(unknown) is None
    assert aircraft_kind(7) == "aircraft" and declared_class(7) is None  # an airship flies, but is none of ours


def test_quadplane_name_and_track_class() -> None:
    assert declared_name(1, {"Q_ENABLE": 1.0}) == "quadplane" and declared_class("quadplane") == "vtol"
    assert declared_name(1, {"Q_ENABLE": 0.0}) == "fixed-wing"
    assert declared_name(2, {"Q_ENABLE": 1.0}) == "quadcopter"  # only a plane becomes a quadplane
    tr = Track()
    tr.set_heartbeat(13, 3)
    assert tr.declared == "hexarotor" and tr.declared_class == "quadcopter"
    tr.set_heartbeat(1, 3)
    tr.set_parameter("Q_ENABLE", 1)
    assert tr.declared == "quadplane" and tr.declared_class == "vtol"
    tr.set_parameter("SOMETHING_ELSE", 3)  # untracked: not kept
    assert tr.parameters == {"Q_ENABLE": 1.0}
    assert tr.copy().declared_class == "vtol"


def _packets(q_enable: float | None = None) -> list[tuple[int, bytes]]:
    """Autopilot (1, 1) FIXED_WING with data; (1, 0) sends QUADROTOR heartbeats with autopilot INVALID (as in
    real tlogs); a ground station relays Q_ENABLE as (1, 190)."""
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    ghost = mavlink2.MAVLink(None, srcSystem=1, srcComponent=0)
    relay = mavlink2.MAVLink(None, srcSystem=1, srcComponent=190)
    out = []
    for k in range(20):
        ms = 1000 + 100 * k
        out.append((ms, ap.attitude_encode(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap)))
        if k % 5 == 0:
            out.append((ms, ap.heartbeat_encode(1, 3, 0, 0, 3).pack(ap)))
            out.append((ms, ghost.heartbeat_encode(2, 8, 0, 0, 4).pack(ghost)))
        if k == 7 and q_enable is not None:
            out.append((ms, relay.param_value_encode(b"Q_ENABLE", q_enable, 9, 1000, 5).pack(relay)))
    return out


def _write(path: Path, packets: list[tuple[int, bytes]]) -> None:
    with open(path, "wb") as f:
        for ms, pkt in packets:
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + ms * 1000) + pkt)


def test_tlog_invalid_autopilot_heartbeat_makes_no_vehicle_and_quadplane_from_relayed_param(tmp_path: Path) -> None:
    path = tmp_path / "fleet.tlog"
    _write(path, _packets(q_enable=1.0))
    tracks = read_tlog(path)
    assert list(tracks) == [(1, 1)]  # no Track for (1, 0) nor the relay
    tr = tracks[(1, 1)]
    assert tr.mav_type == 1 and tr.declared == "quadplane" and tr.declared_class == "vtol"
    _write(path, _packets(q_enable=None))
    tr = read_tlog(path)[(1, 1)]
    assert tr.declared == "fixed-wing" and tr.declared_class == "fixed-wing"


@pytest.mark.parametrize(("autopilot", "mav_type", "custom_mode", "declared"), [
    (3, 1, 19, "quadplane"),  # ArduPlane in QLOITER: a quadplane even with no Q_ENABLE logged
    (3, 1, 25, "quadplane"),  # LOITER_ALT_QLAND
    (3, 1, 24, "fixed-wing"),  # THERMAL is not a Q mode
    (3, 1, 10, "fixed-wing"),  # AUTO
    (12, 1, 19, "fixed-wing"),  # PX4's custom_mode numbers mean something else
    (3, 2, 19, "quadcopter"),  # ArduCopter's mode 19 (AVOID_ADSB): not a plane at all
])
def test_arduplane_q_mode_heartbeat_declares_a_quadplane(tmp_path: Path, autopilot: int, mav_type: int,
                                                         custom_mode: int, declared: str) -> None:
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = []
    for k in range(20):
        ms = 1000 + 100 * k
        packets.append((ms, ap.attitude_encode(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap)))
        if k % 5 == 0:  # the Q mode only from the second heartbeat on, as after a mode change
            mode = custom_mode if k else 0
            packets.append((ms, ap.heartbeat_encode(mav_type, autopilot, 128 | 1, mode, 4).pack(ap)))
    path = tmp_path / "q.tlog"
    _write(path, packets)
    assert read_tlog(path)[(1, 1)].declared == declared
    link = LiveLink("udpin:127.0.0.1:0", start=False, heartbeat=False)
    try:
        for _, pkt in packets:
            link.feed(pkt)
        assert link.track((1, 1)).declared == declared
    finally:
        link.stop()


def test_live_invalid_autopilot_heartbeat_admits_nothing_and_declares_nothing() -> None:
    link = LiveLink("udpin:127.0.0.1:0", start=False, heartbeat=False)
    try:
        for _, pkt in _packets(q_enable=1.0):
            link.feed(pkt)
        assert link.keys() == [(1, 1)]
        tr = link.track((1, 1))
        assert tr.declared == "quadplane" and tr.declared_class == "vtol"
        # the ghost heartbeat alone, from a fresh id, is not a vehicle either
        ghost = mavlink2.MAVLink(None, srcSystem=7, srcComponent=0)
        link.feed(ghost.heartbeat_encode(2, 8, 0, 0, 4).pack(ghost))
        assert (7, 0) not in link.keys() and (7, 0) not in link._probation
    finally:
        link.stop()


def test_every_arducopter_frame_class_has_a_class() -> None:
    from mavclass.telemetry.dataflash import FRAME_CLASS

    heli = {6, 11, 13}  # HELI, HELI_DUAL, HELI_QUAD
    for frame, name in FRAME_CLASS.items():
        assert declared_class(name) == ("helicopter" if frame in heli else "quadcopter"), (frame, name)
