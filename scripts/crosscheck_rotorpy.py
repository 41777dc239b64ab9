#!/usr/bin/env python
"""Multirotor flights from another simulator (RotorPy, MIT licence) as .tlog files, to check
the classifier on dynamics this project did not write.

    pip install -e '.[crosscheck]'
    python scripts/crosscheck_rotorpy.py --out /tmp/rotorpy --flights 12 --seed 1
    mavclass label /tmp/rotorpy --truth /tmp/rotorpy/truth.csv

RotorPy (https://github.com/spencerfolk/rotorpy) integrates its own rigid-body
multirotor with rotor dynamics, parasitic drag and an SE(3) geometric
controller; its vehicles are the AscTec Hummingbird (0.5 kg) and PX4's SIH
quadrotor (1 kg). Each flight follows one of its reference trajectories
(minimum-snap waypoints at 1.5-5 m/s, a Lissajous figure, a circle at 1-5 m/s)
in a steady wind of 0-5 m/s, for ``--seconds`` from the first point of the
trajectory, already airborne. The states go through this project's telemetry
path (the simulator's message scheduler and MAVLink encoder: LOCAL_POSITION_NED
and ATTITUDE at ``--rate`` Hz with jitter, a HEARTBEAT declaring a quadrotor,
armed) into one .tlog per flight, and ``truth.csv`` lists file, class and flight
in the format ``mavclass label --truth`` reads, plus what the flight did.

Frames: RotorPy's world has z up and its body frame is forward-left-up; NED
and forward-right-down are both the rotation by pi about x of those
(diag(1, -1, -1)), so R_ned = D R D, v_ned = D v, rates_frd = D w.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from sim.mavlink.external import crosscheck_options, flight_extremes, fly_flights, write_flight_tlog

VEHICLES = ("hummingbird", "px4-sih")
TRAJECTORIES = ("minsnap", "lissajous", "circle")
D = np.diag([1.0, -1.0, -1.0])
HEIGHT = 10.0  # m above RotorPy's origin


def _params(vehicle: str) -> dict:
    if vehicle == "hummingbird":
        from rotorpy.vehicles.hummingbird_params import quad_params
    else:
        from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params
    return dict(quad_params)


def _trajectory(kind: str, rng: np.random.Generator):
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.trajectories.lissajous_traj import TwoDLissajous
    from rotorpy.trajectories.minsnap import MinSnap

    if kind == "minsnap":
        points = [np.array([0.0, 0.0, HEIGHT])]
        for _ in range(6):
            step, ang = rng.uniform(20.0, 60.0), rng.uniform(0.0, 2 * np.pi)
            points.append(points[-1] + [step * np.cos(ang), step * np.sin(ang), rng.uniform(-3.0, 3.0)])
        return MinSnap(np.array(points), v_avg=float(rng.uniform(1.5, 5.0)), v_max=10.0, verbose=False)
    if kind == "lissajous":
        amp, freq = float(rng.uniform(5.0, 15.0)), float(rng.uniform(0.02, 0.06))
        return TwoDLissajous(A=amp, B=amp, a=2 * np.pi * freq, b=4 * np.pi * freq, height=HEIGHT)
    radius = float(rng.uniform(5.0, 25.0))
    freq = float(rng.uniform(1.0, 5.0)) / (2 * np.pi * radius)  # 1-5 m/s round the circle
    return ThreeDCircularTraj(center=np.array([0.0, 0.0, HEIGHT]), radius=np.array([radius, radius, 0.0]),
                              freq=np.array([freq, freq, 0.0]))


def to_ned_states(x: np.ndarray, v: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """RotorPy states (z-up world, FLU body, quaternions x, y, z, w) -> this project's (T, 12)
    NED states: position, velocity, roll, pitch, yaw, body rates p, q, r."""
    from scipy.spatial.transform import Rotation

    r_ned = D @ Rotation.from_quat(q).as_matrix() @ D
    yaw, pitch, roll = Rotation.from_matrix(r_ned).as_euler("ZYX").T
    return np.column_stack([x @ D, v @ D, roll, pitch, np.unwrap(yaw), w @ D])


def fly_one(job: tuple[int, int, str, float, float, str]) -> dict:
    """Simulate one flight and write its .tlog; returns its truth row."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import ConstantWind
    from rotorpy.world import World


    index, seed, out, seconds, rate, vehicle = job
    rng = np.random.default_rng([seed, index])
    kind = TRAJECTORIES[index % len(TRAJECTORIES)]
    params = _params(vehicle)
    traj = _trajectory(kind, rng)
    wind_speed, wind_dir = float(rng.uniform(0.0, 5.0)), float(rng.uniform(0.0, 2 * np.pi))
    start = traj.update(0.0)
    hover = np.sqrt(params["mass"] * 9.81 / params["num_rotors"] / params["k_eta"])
    initial = {"x": np.asarray(start["x"], float), "v": np.asarray(start["x_dot"], float),
               "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
               "rotor_speeds": np.full(params["num_rotors"], hover)}
    env = Environment(vehicle=Multirotor(params, initial_state=initial), controller=SE3Control(params),
                      trajectory=traj, wind_profile=ConstantWind(wind_speed * np.cos(wind_dir),
                                                                 wind_speed * np.sin(wind_dir), 0.0),
                      sim_rate=100, world=World.empty((-5000, 5000, -5000, 5000, -500, 500)), safety_margin=0.1)
    result = env.run(t_final=seconds, terminate=False)
    s = result["state"]
    states = to_ned_states(s["x"], s["v"], s["q"], s["w"])
    name = f"rotorpy-{index:03d}-{vehicle}-{kind}.tlog"
    write_flight_tlog(Path(out) / name, "quadcopter", result["time"], states, rate, np.random.default_rng([seed, index, 1]))
    return {"file": name, "class": "quadcopter", "flight": "yes", "vehicle": vehicle, "trajectory": kind,
            "wind_m_s": round(wind_speed, 2), "exit": result["exit"].name, **flight_extremes(states)}


@click.command()
@crosscheck_options
@click.option("--vehicle", "vehicles", multiple=True, type=click.Choice(VEHICLES), default=VEHICLES,
              show_default=True, help="RotorPy vehicles, drawn in turn (repeatable).")
def main(out: str, flights: int, seed: int, seconds: float, rate: float, vehicles: tuple[str, ...], jobs: int) -> None:
    """Fly RotorPy multirotors and write them as .tlog files with a truth.csv for `mavclass label --truth`."""
    try:
        import rotorpy  # noqa: F401
    except ImportError as exc:
        raise click.ClickException("RotorPy is not installed: pip install -e '.[crosscheck]'") from exc
    jobs_list = [(i, seed, out, seconds, rate, vehicles[i % len(vehicles)]) for i in range(flights)]
    fly_flights(fly_one, jobs_list, out, jobs, "rotorpy", seed)


if __name__ == "__main__":
    main()
