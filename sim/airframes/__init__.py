"""Registry of airframes: the one place where class names, their order and MAV_TYPEs live.

Adding a fourth airframe is a new module here plus retraining; the classifier
reads its class list from the model file, never from this module.
"""

from __future__ import annotations

from .base import Airframe
from .fixedwing import FixedWing
from .helicopter import Helicopter
from .quadcopter import Quadcopter

AIRFRAMES: dict[str, type[Airframe]] = {
    "quadcopter": Quadcopter,
    "fixed-wing": FixedWing,
    "helicopter": Helicopter,
}
CLASS_NAMES: tuple[str, ...] = tuple(AIRFRAMES)

# MAVLink HEARTBEAT.type of each class (MAV_TYPE_QUADROTOR, MAV_TYPE_FIXED_WING, MAV_TYPE_HELICOPTER).
MAV_TYPES: dict[str, int] = {name: cls.mav_type for name, cls in AIRFRAMES.items()}


def get_airframe(name: str) -> Airframe:
    """A fresh airframe with reference parameters, by class name."""
    try:
        return AIRFRAMES[name]()
    except KeyError:
        raise ValueError(f"unknown airframe {name!r}; known: {', '.join(CLASS_NAMES)}") from None
