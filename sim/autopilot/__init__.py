"""Closed-loop autopilots that fly simulated vehicles through missions.

- :mod:`.mission_plan`: missions as padded leg tables and the tracker that steps through them;
- :mod:`.rotor_missions`, :mod:`.wing_missions`: random missions of each kind of aircraft;
- :mod:`.rotorcraft`: position/velocity/attitude/rate cascade for quadcopter and helicopter
  (gains in :mod:`.rotor_gains`, the pilot's ALT_HOLD sticks in :mod:`.althold`, motor and
  swashplate mixing in :mod:`.mixers`);
- :mod:`.fixedwing`: airspeed, altitude and course hold on throttle and surfaces (the pilot's
  FBWA sticks in :mod:`.fbwa`).
"""

from .fixedwing import FixedWingAutopilot, WingGains
from .mission_plan import PHASES, Leg, MissionPlan, MissionProgress
from .rotorcraft import RotorcraftAutopilot, RotorGains, heli_controls, quad_motor_speeds

__all__ = [
    "PHASES", "FixedWingAutopilot", "Leg", "MissionPlan", "MissionProgress", "RotorGains",
    "RotorcraftAutopilot", "WingGains", "heli_controls", "quad_motor_speeds",
]
