"""What a vehicle says it is: HEARTBEAT.type or a DataFlash firmware / frame message -> a name, and its class.

The declared kind is shown beside the observed class (a mismatch is a
possible spoof); it is never an input to the classifier. Two levels:

- the *name* (:func:`declared_name`, ``Track.declared``) keeps what the
  vehicle said: "quadcopter", "fixed-wing", "helicopter" for the three
  MAV_TYPEs of the classes, else the MAV_TYPE's own lowercase name
  ("hexarotor", "tricopter", "vtol-tiltrotor", "generic", ...) or a frame
  name from a log ("quadplane" for an ArduPlane with Q_ENABLE = 1);
- the *class* (:func:`declared_class`, ``Track.declared_class``): every
  multirotor is the ``quadcopter`` class (real fleets fly hexa-, octo-,
  tri-, Y6 and coaxial frames with the same dynamics), helicopters are
  ``helicopter``, planes ``fixed-wing``, and VTOL types (MAV_TYPE 19-25,
  47 gyrodyne, quadplanes) the ``vtol`` class, which none of the three
  models describes on its own.

:func:`is_aircraft` tells aircraft from the rest (rovers, boats, submarines,
ground stations, gimbals, cameras, peripherals); a generic or unknown type
counts as an aircraft ("unknown", see :func:`aircraft_kind`): nothing it said
rules out that it flies.
"""

from __future__ import annotations

import re

CLASS_VTOL = "vtol"
DECLARED_CLASSES = ("quadcopter", "fixed-wing", "helicopter", CLASS_VTOL)

# MAV_TYPE -> class name, for the airframes the classifier knows (and their names).
MAV_TYPE_CLASS: dict[int, str] = {1: "fixed-wing", 2: "quadcopter", 4: "helicopter"}
CLASS_MAV_TYPE: dict[str, int] = {v: k for k, v in MAV_TYPE_CLASS.items()}

# Other MAV_TYPEs, reported by name (e.g. "hexarotor").
_MAV_TYPE_NAMES: dict[int, str] = {
    0: "generic", 3: "coaxial", 5: "antenna-tracker", 6: "gcs", 7: "airship", 8: "free-balloon",
    9: "rocket", 10: "ground-rover", 11: "surface-boat", 12: "submarine", 13: "hexarotor",
    14: "octorotor", 15: "tricopter", 16: "flapping-wing", 17: "kite", 18: "onboard-controller",
    19: "vtol-duorotor", 20: "vtol-quadrotor", 21: "vtol-tiltrotor", 22: "vtol-fixedrotor",
    23: "vtol-reserved3", 24: "vtol-reserved4", 25: "vtol-reserved5", 26: "gimbal", 27: "adsb",
    28: "parafoil", 29: "dodecarotor", 30: "camera", 31: "charging-station", 32: "flarm", 33: "servo",
    34: "odid", 35: "decarotor", 36: "battery", 37: "parachute", 38: "log", 39: "osd", 40: "imu",
    41: "gps", 42: "winch", 43: "generic-multirotor", 44: "illuminator", 45: "spacecraft-orbiter",
    46: "ground-quadruped", 47: "vtol-gyrodyne", 48: "gripper",
}
NAME_MAV_TYPE: dict[str, int] = {**{v: k for k, v in _MAV_TYPE_NAMES.items()}, **CLASS_MAV_TYPE}

MULTIROTOR_TYPES = frozenset({2, 3, 13, 14, 15, 29, 35, 43})
VTOL_TYPES = frozenset({19, 20, 21, 22, 23, 24, 25, 47})
# MAV_TYPEs of components that are not vehicles at all: GCS, antenna tracker, onboard controller, gimbal,
# ADS-B, camera, charging station, FLARM, servo, OpenDroneID, battery, parachute, log, OSD, IMU, GPS,
# winch, illuminator, gripper. Their heartbeats never make a Track.
NON_VEHICLE_TYPES = frozenset({5, 6, 18, 26, 27, 30, 31, 32, 33, 34, 36, 37, 38, 39, 40, 41, 42, 44, 48})
# Vehicles that are not aircraft.
SURFACE_TYPES = frozenset({10, 11, 12, 45, 46})
UNKNOWN_TYPES = frozenset({0})

# Names a log may give (frames, firmware) -> class; MAV_TYPE names map through their type.
_NAME_CLASS: dict[str, str] = {
    "copter": "quadcopter", "multirotor": "quadcopter", "y6": "quadcopter", "bicopter": "quadcopter",
    "singlecopter": "quadcopter", "quadplane": CLASS_VTOL, "vtol": CLASS_VTOL,
}


def _as_type(name_or_type: int | str | None) -> int | None:
    if name_or_type is None or isinstance(name_or_type, bool):
        return None
    if isinstance(name_or_type, int):
        return int(name_or_type)
    text = str(name_or_type).strip().lower()
    if text.lstrip("-").isdigit():
        return int(text)
    if text.startswith("mav-type-") and text[9:].isdigit():
        return int(text[9:])
    return NAME_MAV_TYPE.get(text)


def declared_class(name_or_type: int | str | None) -> str | None:
    """The class a declared name or MAV_TYPE belongs to: "quadcopter" (any multirotor), "fixed-wing",
    "helicopter", "vtol", or None (not an aircraft, generic, unknown)."""
    if isinstance(name_or_type, str):
        text = name_or_type.strip().lower()
        if text in DECLARED_CLASSES:
            return text
        if text in _NAME_CLASS:
            return _NAME_CLASS[text]
    mt = _as_type(name_or_type)
    if mt is None:
        return None
    if mt in MULTIROTOR_TYPES:
        return "quadcopter"
    if mt in VTOL_TYPES:
        return CLASS_VTOL
    return MAV_TYPE_CLASS.get(mt)


def aircraft_kind(name_or_type: int | str | None) -> str:
    """"aircraft", "not-aircraft" or "unknown" (generic MAV_TYPE 0, a name or type we do not know, None)."""
    if declared_class(name_or_type) is not None:
        return "aircraft"
    mt = _as_type(name_or_type)
    if mt is None or mt in UNKNOWN_TYPES:
        return "unknown"
    if mt in NON_VEHICLE_TYPES or mt in SURFACE_TYPES:
        return "not-aircraft"
    if mt in _MAV_TYPE_NAMES:  # airship, balloon, rocket, flapping wing, kite, parafoil: they fly
        return "aircraft"
    return "unknown"


def is_aircraft(name_or_type: int | str | None) -> bool:
    """False for rovers, boats, submarines, ground stations, gimbals, cameras and other peripherals;
    True for aircraft and for generic / unknown declarations (benefit of the doubt: see :func:`aircraft_kind`)."""
    return aircraft_kind(name_or_type) != "not-aircraft"


def declared_name(mav_type: int | None, parameters: dict[str, float] | None = None) -> str | None:
    """A short name for any MAV_TYPE: a class name if known, else the MAV_TYPE's own name.

    ``parameters`` (the vehicle's, as far as they were seen) refine it: a
    fixed-wing with Q_ENABLE = 1 is an ArduPlane quadplane, "quadplane".
    """
    if mav_type is None:
        return None
    mt = int(mav_type)
    if mt == 1 and parameters and parameters.get("Q_ENABLE") == 1:
        return "quadplane"
    return MAV_TYPE_CLASS.get(mt) or _MAV_TYPE_NAMES.get(mt, f"mav-type-{mt}")


_FRAME = re.compile(r"\bframe\s*[:=]?\s*([A-Za-z0-9_+-]+)", re.IGNORECASE)
_FRAME_CLASS = {
    "QUAD": "quadcopter", "X": "quadcopter", "H": "quadcopter", "PLUS": "quadcopter",
    "HELI": "helicopter", "HELI_DUAL": "helicopter", "HELIQUAD": "helicopter",
    "HEXA": "hexarotor", "OCTA": "octorotor", "OCTAQUAD": "octorotor", "Y6": "hexarotor",
    "TRI": "tricopter", "DODECAHEXA": "dodecarotor", "DECA": "decarotor",
    "COAX": "coaxial", "SINGLE": "singlecopter", "BICOPTER": "bicopter",
}
_FIRMWARE = (
    (re.compile(r"trad\s*heli|\bheli\b|arducopter[-_ ]?heli|copter[-_ ]?heli", re.IGNORECASE), "helicopter"),
    (re.compile(r"arduplane|apm:plane|\bplane\b", re.IGNORECASE), "fixed-wing"),
    (re.compile(r"arducopter|apm:copter|\bcopter\b", re.IGNORECASE), "copter"),
)


def firmware_kind(text: str) -> str | None:
    """What a firmware / frame text says: "fixed-wing", "helicopter", "copter" (multirotor,
    frame unknown), a frame name such as "quadcopter" / "hexarotor", or None.

    Accepts "ArduCopter V3.3", "APM:Copter V3.4", "ArduPlane V3.1.2",
    "Frame: QUAD", "Frame: HELI", "ArduCopter V4.0 TradHeli"...
    """
    m = _FRAME.search(text)
    if m:
        name = m.group(1).upper()
        for key in sorted(_FRAME_CLASS, key=len, reverse=True):
            if name == key or name.startswith(key):
                return _FRAME_CLASS[key]
    for rx, kind in _FIRMWARE:
        if rx.search(text):
            return kind
    return None


def combine_kinds(kinds: list[str]) -> str | None:
    """One declared name from several log messages: a frame beats the bare "copter" firmware,
    an ArduCopter log without a frame message is taken as a quadcopter (its default frame), and
    ArduPlane firmware with a multirotor frame is a quadplane."""
    specific = [k for k in kinds if k != "copter"]
    if "helicopter" in specific:
        return "helicopter"
    if "fixed-wing" in specific and any(k != "fixed-wing" for k in specific):
        return "quadplane"  # ArduPlane logs its VTOL motors' frame ("QuadPlane Frame: QUAD/H") only as a quadplane
    if specific:
        return specific[-1]
    return "quadcopter" if kinds else None
