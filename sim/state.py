"""The canonical 12-state every airframe reports, in MAVLink's frames (NED world, FRD body).

Index layout (DESIGN.md): x, y, z (m, NED), vx, vy, vz (m/s, NED), roll, pitch,
yaw (rad), p, q, r (rad/s, body FRD). Kept in one place so the simulator, the
telemetry layer and the model agree on it.
"""

from __future__ import annotations

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r",
)
N_STATE = len(STATE_NAMES)

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
RATES = slice(9, 12)
YAW = 8
