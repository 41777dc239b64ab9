"""Simulated vehicles' telemetry as MAVLink 2 packets, merged into one time-ordered stream.

Each vehicle is its own MAVLink system (own system id, component 1, own packet
sequence and ``time_boot_ms``), packed by pymavlink exactly as an autopilot
would send it: HEARTBEAT at 1 Hz with a declared MAV_TYPE, LOCAL_POSITION_NED
and ATTITUDE at their own rates. The declared type can lie (``spoof``) so that
spoof detection has something to detect.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from .schedule import VehicleTelemetry

DECLARE_CHOICES: tuple[str, ...] = ("true", "generic", "spoof")

AUTOPILOTS: dict[str, int] = {
    "ardupilotmega": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
    "generic": mavlink2.MAV_AUTOPILOT_GENERIC,
}

# An armed vehicle flying a mission under an autopilot.
BASE_MODE_FLYING = (
    mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
    | mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
    | mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
    | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
)
# ArduPilot custom_mode numbers for AUTO: Plane 10, Copter (and TradHeli) 3.
_ARDUPILOT_AUTO_MODE = {mavlink2.MAV_TYPE_FIXED_WING: 10}
_ARDUPILOT_COPTER_AUTO = 3


def _class_mav_types() -> dict[str, int]:
    """Class name -> true MAV_TYPE, from the airframe registry (the one place they live)."""
    from sim.airframes import MAV_TYPES

    return dict(MAV_TYPES)


def declared_mav_type(kind: str, declare: str, rng: np.random.Generator) -> int:
    """The MAV_TYPE a vehicle of class ``kind`` announces under ``--declare``.

    ``true``: its own type; ``generic``: MAV_TYPE_GENERIC; ``spoof``: the type
    of another class, drawn with ``rng`` (never its own).
    """
    types = _class_mav_types()
    if kind not in types:
        raise ValueError(f"unknown vehicle class {kind!r}; known: {', '.join(types)}")
    if declare == "true":
        return types[kind]
    if declare == "generic":
        return mavlink2.MAV_TYPE_GENERIC
    if declare == "spoof":
        others = sorted({t for name, t in types.items() if name != kind and t != types[kind]})
        return int(others[int(rng.integers(len(others)))])
    raise ValueError(f"declare must be one of {', '.join(DECLARE_CHOICES)}, got {declare!r}")


@dataclass
class EmittedVehicle:
    """One simulated MAVLink system: who it is, what it claims to be, what it sends."""

    sysid: int
    kind: str  # true class name, e.g. "quadcopter"
    declared_type: int  # HEARTBEAT.type it sends
    telemetry: VehicleTelemetry
    autopilot: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    compid: int = 1

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255 or not 0 <= self.compid <= 255:
            raise ValueError(f"system id must be 1..255 and component 0..255, got {self.sysid}/{self.compid}")

    def base_mode(self) -> int:
        """Armed and flying in AUTO; the custom-mode flag only where custom_mode means something."""
        if self.autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return BASE_MODE_FLYING
        return BASE_MODE_FLYING & ~mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    def custom_mode(self) -> int:
        """custom_mode an ArduPilot in AUTO would send for the declared type (0 for other autopilots)."""
        if self.autopilot != mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return 0
        return _ARDUPILOT_AUTO_MODE.get(self.declared_type, _ARDUPILOT_COPTER_AUTO)


# event kinds, in the order they go out when times tie
_HEARTBEAT, _POSITION, _ATTITUDE = 0, 1, 2


def _schedule(telemetry: Sequence[VehicleTelemetry]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All messages of all vehicles as (t seconds, vehicle index, kind, sample index), time-ordered."""
    t, veh, kind, idx = [], [], [], []
    for i, tel in enumerate(telemetry):
        for k, ms in ((_HEARTBEAT, tel.heartbeat_time_ms), (_POSITION, tel.position_time_ms),
                      (_ATTITUDE, tel.attitude_time_ms)):
            t.append(tel.seconds(ms))
            veh.append(np.full(len(ms), i))
            kind.append(np.full(len(ms), k))
            idx.append(np.arange(len(ms)))
    t_all, v_all, k_all, i_all = (np.concatenate(a) for a in (t, veh, kind, idx))
    order = np.lexsort((i_all, k_all, v_all, t_all))
    return t_all[order], v_all[order], k_all[order], i_all[order]


def count_messages(vehicles: Sequence[EmittedVehicle]) -> int:
    """How many packets :func:`encode_stream` will produce."""
    return sum(len(v.telemetry.heartbeat_time_ms) + len(v.telemetry.position_time_ms)
               + len(v.telemetry.attitude_time_ms) for v in vehicles)


class PacketEncoder:
    """MAVLink 2 packers of a fixed set of vehicles, kept across calls (own packet sequence each).

    A streamed fleet encodes one chunk of telemetry after another; the sequence numbers
    run on from chunk to chunk as they would on a real link.
    """

    def __init__(self, vehicles: Sequence[EmittedVehicle]) -> None:
        sysids = [(v.sysid, v.compid) for v in vehicles]
        if len(set(sysids)) != len(sysids):
            raise ValueError(f"each vehicle needs its own (system id, component id); got {sysids}")
        self.links = [mavlink2.MAVLink(None, srcSystem=v.sysid, srcComponent=v.compid) for v in vehicles]
        for link in self.links:
            link.robust_parsing = True

    def encode(self, vehicles: Sequence[EmittedVehicle],
               telemetry: Sequence[VehicleTelemetry] | None = None) -> Iterator[tuple[float, bytes]]:
        """Yield (t s, packet) for every message of ``telemetry`` (default: each vehicle's own), in send order."""
        tels = [v.telemetry for v in vehicles] if telemetry is None else list(telemetry)
        if len(tels) != len(self.links) or len(vehicles) != len(self.links):
            raise ValueError("one telemetry per vehicle of the encoder")
        if not tels:
            return
        t, veh, kind, idx = _schedule(tels)
        for tk, vi, k, j in zip(t.tolist(), veh.tolist(), kind.tolist(), idx.tolist(), strict=True):
            v, link, tel = vehicles[vi], self.links[vi], tels[vi]
            if k == _POSITION:
                p = tel.position[j].tolist()
                msg = link.local_position_ned_encode(int(tel.position_time_ms[j]), *p)
            elif k == _ATTITUDE:
                a = tel.attitude[j].tolist()
                msg = link.attitude_encode(int(tel.attitude_time_ms[j]), *a)
            else:
                msg = link.heartbeat_encode(
                    v.declared_type, v.autopilot, v.base_mode(), v.custom_mode(), mavlink2.MAV_STATE_ACTIVE, 3,
                )
            packet = msg.pack(link)
            link.seq = (link.seq + 1) % 256  # MAVLink.send() would advance it; we pack without sending
            yield tk, packet


def encode_stream(vehicles: Sequence[EmittedVehicle]) -> Iterator[tuple[float, bytes]]:
    """Yield (trajectory time s, MAVLink 2 packet) for every message of every vehicle, in send order.

    Packing is lazy, so a long multi-vehicle stream costs no memory up front.
    """
    encoder = PacketEncoder(vehicles)
    yield from encoder.encode(vehicles)
