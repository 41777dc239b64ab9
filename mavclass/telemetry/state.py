"""The canonical 12-state layout (DESIGN.md), as the tool reads it: x, y, z (m, NED), vx, vy, vz
(m/s, NED), roll, pitch, yaw (rad), p, q, r (rad/s, body FRD).

The simulator writes the same layout (``sim/state.py``, which must not import the tool); a test
checks the two agree.
"""

from __future__ import annotations

STATE_NAMES: tuple[str, ...] = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
N_STATE = len(STATE_NAMES)

POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
ATTITUDE = slice(6, 9)
RATES = slice(9, 12)
ROLL, PITCH, YAW = 6, 7, 8
