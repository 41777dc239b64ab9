"""Closed-loop autopilots that fly simulated vehicles through missions.

- :mod:`.mission_plan`: missions as padded leg tables and the tracker that steps through them;
- :mod:`.rotor_missions`, :mod:`.wing_missions`: random missions of each kind of aircraft;
- :mod:`.rotorcraft`: position/velocity/attitude/rate cascade for quadcopter and helicopter;
- :mod:`.fixedwing`: airspeed, altitude and course hold on throttle and surfaces.
"""

from .fixedwing import FixedWingAutopilot, WingGains
from .mission_plan import PHASES, Leg, MissionPlan, MissionProgress
from .rotorcraft import RotorcraftAutopilot, RotorGains, heli_controls, quad_motor_speeds

__all__ = [
    "PHASES", "FixedWingAutopilot", "Leg", "MissionPlan", "MissionProgress", "RotorGains",
    "RotorcraftAutopilot", "WingGains", "heli_controls", "quad_motor_speeds",
]
