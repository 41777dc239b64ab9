"""The cross-check scripts put another simulator's states in this project's frames the way a vehicle's
own reports would: RotorPy's z-up world and forward-left-up body become NED and forward-right-down,
and PyFly's body-frame ground velocity becomes NED velocity."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def to_ned_states():
    return _script("crosscheck_rotorpy").to_ned_states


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


@pytest.fixture(scope="module")
def pyfly_states():
    return _script("crosscheck_pyfly").ned_states


def _pyfly_one(ned_states, roll=0.0, pitch=0.0, yaw=0.0, uvw=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    return ned_states(np.array([[roll, pitch, yaw]]), np.array([uvw]), np.array([[1.0, 2.0, -100.0]]),
                      np.array([rates]))[0]


@pytest.mark.parametrize(("yaw", "north", "east"), [(0.0, 20.0, 0.0), (np.pi / 2, 0.0, 20.0), (-np.pi / 2, 0.0, -20.0)])
def test_pyfly_forward_speed_goes_where_the_nose_points(pyfly_states, yaw: float, north: float, east: float) -> None:
    s = _pyfly_one(pyfly_states, yaw=yaw, uvw=(20.0, 0.0, 0.0), rates=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(s[0:3], [1.0, 2.0, -100.0])
    np.testing.assert_allclose(s[3:6], [north, east, 0.0], atol=1e-12)
    np.testing.assert_allclose(s[6:9], [0.0, 0.0, yaw], atol=1e-12)
    np.testing.assert_allclose(s[9:12], [0.1, 0.2, 0.3])  # body rates are already forward-right-down


def test_pyfly_nose_up_climbs_and_a_right_bank_turns_sideslip_down(pyfly_states) -> None:
    """Nose up 0.1 rad at 20 m/s along the body climbs (negative down-speed); banked right, a body
    sideways (starboard) speed points east and down."""
    s = _pyfly_one(pyfly_states, pitch=0.1, uvw=(20.0, 0.0, 0.0))
    np.testing.assert_allclose(s[3:6], [20.0 * np.cos(0.1), 0.0, -20.0 * np.sin(0.1)], atol=1e-12)
    s = _pyfly_one(pyfly_states, roll=0.3, uvw=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(s[3:6], [0.0, np.cos(0.3), np.sin(0.3)], atol=1e-12)
