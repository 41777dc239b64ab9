"""What a vehicle says it is: HEARTBEAT.type or a DataFlash firmware / frame message -> a name.

The declared kind is shown beside the observed class (a mismatch is a
possible spoof); it is never an input to the classifier. Names of the three
known classes follow DESIGN.md ("quadcopter", "fixed-wing", "helicopter");
other MAV_TYPEs keep their own lowercase name ("hexarotor", "generic", ...).
"""

from __future__ import annotations

import re

# MAV_TYPE -> class name, for the airframes the classifier knows.
MAV_TYPE_CLASS: dict[int, str] = {1: "fixed-wing", 2: "quadcopter", 4: "helicopter"}
CLASS_MAV_TYPE: dict[str, int] = {v: k for k, v in MAV_TYPE_CLASS.items()}

# Other multirotors (declared as such, reported by name, e.g. "hexarotor").
_MAV_TYPE_NAMES: dict[int, str] = {
    0: "generic", 3: "coaxial", 5: "antenna-tracker", 6: "gcs", 7: "airship", 8: "free-balloon",
    9: "rocket", 10: "ground-rover", 11: "surface-boat", 12: "submarine", 13: "hexarotor",
    14: "octorotor", 15: "tricopter", 16: "flapping-wing", 17: "kite", 18: "onboard-controller",
    19: "vtol-duorotor", 20: "vtol-quadrotor", 21: "vtol-tiltrotor", 26: "gimbal", 27: "adsb",
    28: "parafoil", 29: "dodecarotor", 30: "camera", 35: "decarotor", 43: "generic-multirotor",
    47: "vtol-gyrodyne",
}


def declared_class(mav_type: int | None) -> str | None:
    """The class name for a MAV_TYPE of a known airframe, else None."""
    if mav_type is None:
        return None
    return MAV_TYPE_CLASS.get(int(mav_type))


def declared_name(mav_type: int | None) -> str | None:
    """A short name for any MAV_TYPE: a class name if known, else the MAV_TYPE's own name."""
    if mav_type is None:
        return None
    mt = int(mav_type)
    return MAV_TYPE_CLASS.get(mt) or _MAV_TYPE_NAMES.get(mt, f"mav-type-{mt}")


_FRAME = re.compile(r"\bframe\s*[:=]?\s*([A-Za-z0-9_+-]+)", re.IGNORECASE)
_FRAME_CLASS = {
    "QUAD": "quadcopter", "X": "quadcopter", "H": "quadcopter", "PLUS": "quadcopter",
    "HELI": "helicopter", "HELI_DUAL": "helicopter", "HELIQUAD": "helicopter",
    "HEXA": "hexarotor", "OCTA": "octorotor", "OCTAQUAD": "octorotor", "Y6": "hexarotor",
    "TRI": "tricopter", "DODECAHEXA": "dodecarotor", "DECA": "decarotor",
}
_FIRMWARE = (
    (re.compile(r"trad\s*heli|\bheli\b|arducopter[-_ ]?heli|copter[-_ ]?heli", re.IGNORECASE), "helicopter"),
    (re.compile(r"arduplane|apm:plane|\bplane\b", re.IGNORECASE), "fixed-wing"),
    (re.compile(r"arducopter|apm:copter|\bcopter\b", re.IGNORECASE), "copter"),
)


def firmware_kind(text: str) -> str | None:
    """What a firmware / frame text says: "fixed-wing", "helicopter", "copter" (multirotor,
    frame unknown), a frame class such as "quadcopter" / "hexarotor", or None.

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
    and an ArduCopter log without a frame message is taken as a quadcopter (its default frame)."""
    specific = [k for k in kinds if k != "copter"]
    if "helicopter" in specific:
        return "helicopter"
    if specific:
        return specific[-1]
    return "quadcopter" if kinds else None
