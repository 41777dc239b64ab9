"""scripts/crosscheck_rotorpy.py: RotorPy's z-up world and forward-left-up body become NED and
forward-right-down the way a vehicle's own attitude report would put them."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "crosscheck_rotorpy.py"


@pytest.fixture(scope="module")
def to_ned_states():
    spec = importlib.util.spec_from_file_location("crosscheck_rotorpy", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.to_ned_states


def _one(to_ned_states, rotation: Rotation, x=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)):
    return to_ned_states(np.array([x]), np.array([v]), rotation.as_quat()[None, :], np.array([w]))[0]


def test_position_velocity_and_rates_map_to_ned_and_frd(to_ned_states) -> None:
    s = _one(to_ned_states, Rotation.identity(), x=(3.0, 2.0, 10.0), v=(1.0, -2.0, 0.5), w=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(s[0:3], [3.0, -2.0, -10.0])  # 10 m up is down = -10
    np.testing.assert_allclose(s[3:6], [1.0, 2.0, -0.5])  # climbing is negative down-speed
    np.testing.assert_allclose(s[6:9], [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(s[9:12], [0.1, -0.2, -0.3])  # a left-axis rate is minus a right-axis rate


@pytest.mark.parametrize(("axis", "column", "sign"), [("x", 6, 1.0), ("y", 7, -1.0), ("z", 8, -1.0)])
def test_attitude_angles_keep_their_sense(to_ned_states, axis: str, column: int, sign: float) -> None:
    """Left wing up is a right roll; nose down about the left axis is negative pitch; turning left
    (counter-clockwise seen from above, z up) is negative yaw in NED."""
    angle = 0.3
    s = _one(to_ned_states, Rotation.from_euler(axis, angle))
    expected = np.zeros(3)
    expected[column - 6] = sign * angle
    np.testing.assert_allclose(s[6:9], expected, atol=1e-12)
