#!/usr/bin/env python
"""Fixed-wing flights from another simulator (PyFly, MIT licence) as .tlog files, to check the
classifier on aerodynamics this project did not write.

    pip install -e '.[crosscheck]'
    python scripts/crosscheck_pyfly.py --out /tmp/pyfly --flights 12 --seed 1
    mavclass label /tmp/pyfly --truth /tmp/pyfly/truth.csv

PyFly (https://github.com/eivindeb/pyfly) integrates a 6-DOF fixed-wing model
with the Skywalker X8 flying wing's parameters (3.4 kg, 2.1 m span), identified
in the wind tunnel (Gryte et al. 2018), with nonlinear lift and drag past
stall; it ships a PID attitude and airspeed controller tuned for the X8. This
script adds the guidance a fixed-wing autopilot flies with: a course loop
that commands bank (up to ``BANK_LIMIT``) and an altitude loop that commands
pitch, and draws one of three flights per vehicle: waypoint-like legs (a new
course, height and airspeed every 8-15 s), loiter circles at a constant bank
with a reversal, or climbs and descents of 15-30 m. Each flies in a steady
wind of 0-7 m/s with Gauss-Markov gusts of up to 1 m/s (PyFly's own Dryden
turbulence is left off: in version 0.1.2 its gust model is built with its
arguments out of order), already airborne, for ``--seconds``. The states go
through this project's telemetry path (the simulator's message scheduler and
MAVLink encoder: LOCAL_POSITION_NED and ATTITUDE at ``--rate`` Hz with
jitter, a HEARTBEAT declaring a fixed-wing, armed) into one .tlog per flight,
and ``truth.csv`` lists file, class and flight as ``mavclass label --truth``
reads it, plus what the flight did.

Frames: PyFly's are already NED and forward-right-down (Beard and McLain's
conventions); its velocity is the ground velocity in the body frame, turned
to NED here with the attitude.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from sim.mavlink.external import crosscheck_options, flight_extremes, fly_flights, write_flight_tlog

FLIGHTS = ("legs", "loiter", "climbs")
BANK_LIMIT = np.radians(45.0)  # ArduPlane's ROLL_LIMIT_DEG default
PITCH_LIMIT = np.radians(20.0)
AIRSPEED = (15.0, 22.0)  # m/s, the X8's cruise range
HEIGHT = 100.0  # m above PyFly's origin
GUST_TAU = 3.0  # s, the gusts' correlation time


def ned_states(euler: np.ndarray, uvw: np.ndarray, ned: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """PyFly's roll, pitch, yaw, body-frame ground velocity, NED position and body rates -> this
    project's (T, 12) NED states: position, velocity, roll, pitch, yaw, body rates p, q, r."""
    from scipy.spatial.transform import Rotation

    body_to_ned = Rotation.from_euler("ZYX", euler[:, ::-1]).as_matrix()  # yaw, pitch, roll
    v_ned = np.einsum("tij,tj->ti", body_to_ned, uvw)
    return np.column_stack([ned, v_ned, euler[:, 0], euler[:, 1], np.unwrap(euler[:, 2]), rates])


def wrap(angle: float) -> float:
    return (angle + np.pi) % (2 * np.pi) - np.pi


class Guidance:
    """Course -> bank and height -> pitch loops over one drawn flight plan (targets over time)."""

    def __init__(self, kind: str, seconds: float, course0: float, rng: np.random.Generator) -> None:
        self.kind = kind
        self.plan: list[tuple[float, float, float, float]] = []  # (until, course or bank, height, airspeed)
        t, course, height = 0.0, course0, HEIGHT
        airspeed = float(rng.uniform(*AIRSPEED))
        if kind == "loiter":
            bank = float(rng.uniform(20.0, 40.0)) * rng.choice([-1.0, 1.0])
            while t < seconds:
                t += float(rng.uniform(15.0, 30.0))
                self.plan.append((t, np.radians(bank), height, airspeed))
                bank = -bank
            return
        while t < seconds:
            t += float(rng.uniform(8.0, 15.0))
            course = wrap(course + float(rng.uniform(40.0, 150.0)) * np.pi / 180 * rng.choice([-1.0, 1.0]))
            step = rng.uniform(15.0, 30.0) * rng.choice([-1.0, 1.0]) if kind == "climbs" else rng.uniform(-5.0, 5.0)
            height = float(np.clip(height + step, HEIGHT - 40.0, HEIGHT + 40.0))
            airspeed = float(rng.uniform(*AIRSPEED))
            self.plan.append((t, course, height, airspeed))

    def targets(self, t: float) -> tuple[float, float, float]:
        for until, a, h, v in self.plan:
            if t < until:
                return a, h, v
        return self.plan[-1][1:]

    def references(self, t: float, course: float, height: float) -> tuple[float, float, float]:
        """(bank, pitch, airspeed) references for PyFly's attitude controller."""
        a, h, v = self.targets(t)
        bank = a if self.kind == "loiter" else 1.2 * wrap(a - course)
        pitch = 0.03 + 0.04 * (h - height)
        return float(np.clip(bank, -BANK_LIMIT, BANK_LIMIT)), float(np.clip(pitch, -PITCH_LIMIT, PITCH_LIMIT)), v


def fly_one(job: tuple[int, int, str, float, float]) -> dict:
    """Simulate one flight and write its .tlog; returns its truth row."""
    from pyfly.pid_controller import PIDController
    from pyfly.pyfly import PyFly


    index, seed, out, seconds, rate = job
    rng = np.random.default_rng([seed, index])
    kind = FLIGHTS[index % len(FLIGHTS)]
    course0 = float(rng.uniform(-np.pi, np.pi))
    wind_speed, wind_dir = float(rng.uniform(0.0, 7.0)), float(rng.uniform(-np.pi, np.pi))
    gust_sigma = float(rng.uniform(0.0, 1.0))
    mean_wind = np.array([wind_speed * np.cos(wind_dir), wind_speed * np.sin(wind_dir), 0.0])
    guidance = Guidance(kind, seconds, course0, rng)
    airspeed0 = guidance.targets(0.0)[2]
    sim = PyFly(config_kw={"turbulence": False})
    sim.seed(int(rng.integers(2**31)))
    air_body = np.array([airspeed0 * np.cos(0.03), 0.0, airspeed0 * np.sin(0.03)])  # level, 0.03 rad nose up
    to_body = np.array([[np.cos(course0), np.sin(course0), 0.0], [-np.sin(course0), np.cos(course0), 0.0], [0, 0, 1]])
    uvw0 = air_body + to_body @ mean_wind
    sim.reset(state={"roll": 0.0, "pitch": 0.03, "yaw": course0, "omega_p": 0.0, "omega_q": 0.0, "omega_r": 0.0,
                     "position_n": 0.0, "position_e": 0.0, "position_d": -HEIGHT, "velocity_u": float(uvw0[0]),
                     "velocity_v": float(uvw0[1]), "velocity_w": float(uvw0[2]), "wind": list(mean_wind)})
    pid = PIDController(sim.dt)
    steps = int(round(seconds / sim.dt))
    gust = np.zeros(3)
    keep = np.exp(-sim.dt / GUST_TAU)
    log = np.zeros((steps + 1, 12))
    exit_reason = "completed"
    for i in range(steps + 1):
        s = sim.state
        euler = np.array([s["roll"].value, s["pitch"].value, s["yaw"].value])
        log[i] = [s["position_n"].value, s["position_e"].value, s["position_d"].value,
                  s["velocity_u"].value, s["velocity_v"].value, s["velocity_w"].value, *euler,
                  s["omega_p"].value, s["omega_q"].value, s["omega_r"].value]
        if i == steps:
            break
        v_ned = ned_states(euler[None], log[i:i + 1, 3:6], log[i:i + 1, 0:3], log[i:i + 1, 9:12])[0, 3:6]
        bank, pitch, airspeed = guidance.references(i * sim.dt, float(np.arctan2(v_ned[1], v_ned[0])), -log[i, 2])
        pid.set_reference(phi=bank, theta=pitch, va=airspeed)
        gust = keep * gust + np.sqrt(1 - keep**2) * gust_sigma * rng.standard_normal(3)
        sim.wind.steady = list(mean_wind + gust * [1.0, 1.0, 0.5])
        ok, info = sim.step(pid.get_action(euler[0], euler[1], s["Va"].value, log[i, 9:12]))
        if not ok:
            exit_reason = f"constraint {info.get('termination')}"
            log = log[: i + 1]
            break
    t = np.arange(len(log)) * sim.dt
    states = ned_states(log[:, 6:9], log[:, 3:6], log[:, 0:3], log[:, 9:12])
    name = f"pyfly-{index:03d}-x8-{kind}.tlog"
    write_flight_tlog(Path(out) / name, "fixed-wing", t, states, rate, np.random.default_rng([seed, index, 1]))
    return {"file": name, "class": "fixed-wing", "flight": "yes", "vehicle": "skywalker-x8", "trajectory": kind,
            "wind_m_s": round(wind_speed, 2), "gust_m_s": round(gust_sigma, 2), "exit": exit_reason,
            "seconds": round(float(t[-1]), 2), **flight_extremes(states)}


@click.command()
@crosscheck_options
def main(out: str, flights: int, seed: int, seconds: float, rate: float, jobs: int) -> None:
    """Fly PyFly's Skywalker X8 and write the flights as .tlog files with a truth.csv for `mavclass label --truth`."""
    try:
        import pyfly  # noqa: F401
    except ImportError as exc:
        raise click.ClickException("PyFly is not installed: pip install -e '.[crosscheck]'") from exc
    jobs_list = [(i, seed, out, seconds, rate) for i in range(flights)]
    fly_flights(fly_one, jobs_list, out, jobs, "pyfly", seed)


if __name__ == "__main__":
    main()
