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

import csv
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import click
import numpy as np

VEHICLES = ("hummingbird", "px4-sih")
TRAJECTORIES = ("minsnap", "lissajous", "circle")
D = np.diag([1.0, -1.0, -1.0])
START_UNIX = 1_765_000_000.0  # fixed, so files are reproducible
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

    from sim.mavlink.encoder import EmittedVehicle, declared_mav_type, encode_stream
    from sim.mavlink.schedule import vehicle_telemetry
    from sim.mavlink.tlog_writer import write_tlog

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
    telemetry = vehicle_telemetry(result["time"], states, position_rate=rate, attitude_rate=rate,
                                  rng=np.random.default_rng([seed, index, 1]), boot_ms=60_000)
    mav_type = declared_mav_type("quadcopter", "true", rng)
    name = f"rotorpy-{index:03d}-{vehicle}-{kind}.tlog"
    write_tlog(Path(out) / name, encode_stream([EmittedVehicle(1, "quadcopter", mav_type, telemetry)]), START_UNIX)
    tilt = np.degrees(np.arccos(np.clip(np.cos(states[:, 6]) * np.cos(states[:, 7]), -1.0, 1.0)))
    return {"file": name, "class": "quadcopter", "flight": "yes", "vehicle": vehicle, "trajectory": kind,
            "wind_m_s": round(wind_speed, 2), "exit": result["exit"].name,
            "max_speed_m_s": round(float(np.linalg.norm(states[:, 3:6], axis=1).max()), 2),
            "max_tilt_deg": round(float(tilt.max()), 1),
            "max_rate_deg_s": round(float(np.degrees(np.linalg.norm(states[:, 9:12], axis=1)).max()), 1)}


@click.command()
@click.option("--out", type=click.Path(file_okay=False), required=True, help="Folder for the .tlog files and truth.csv.")
@click.option("--flights", default=12, show_default=True, type=click.IntRange(1, 1000))
@click.option("--seed", default=1, show_default=True, type=int)
@click.option("--seconds", default=60.0, show_default=True, type=click.FloatRange(12.0, 600.0),
              help="Seconds of flight each.")
@click.option("--rate", default=25.0, show_default=True, type=click.FloatRange(1.0, 100.0),
              help="LOCAL_POSITION_NED and ATTITUDE rate (Hz).")
@click.option("--vehicle", "vehicles", multiple=True, type=click.Choice(VEHICLES), default=VEHICLES,
              show_default=True, help="RotorPy vehicles, drawn in turn (repeatable).")
@click.option("-j", "--jobs", default=2, show_default=True, type=click.IntRange(1, 64), help="Worker processes.")
def main(out: str, flights: int, seed: int, seconds: float, rate: float, vehicles: tuple[str, ...], jobs: int) -> None:
    """Fly RotorPy multirotors and write them as .tlog files with a truth.csv for `mavclass label --truth`."""
    try:
        import rotorpy  # noqa: F401
    except ImportError as exc:
        raise click.ClickException("RotorPy is not installed: pip install -e '.[crosscheck]'") from exc
    from tqdm import tqdm

    Path(out).mkdir(parents=True, exist_ok=True)
    jobs_list = [(i, seed, out, seconds, rate, vehicles[i % len(vehicles)]) for i in range(flights)]
    with ProcessPoolExecutor(jobs) as pool:
        rows = list(tqdm(pool.map(fly_one, jobs_list), total=flights, desc="rotorpy flights", unit="flight"))
    truth = Path(out) / "truth.csv"
    with truth.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    click.echo(f"wrote {flights} .tlog files and {truth} (seed {seed}); now: mavclass label {out} --truth {truth}")


if __name__ == "__main__":
    main()
