#!/usr/bin/env python
"""Write the small sample logs in logs/ from the simulator, deterministically (fixed seed and start time).

    python scripts/make_sample_logs.py [--out logs] [--family missions] [--seed 2026]

Writes one .tlog per class, one three-vehicle .tlog with a spoofing vehicle,
one DataFlash .bin per class in the current firmware layout and three in
older layouts, then prints each file's size. logs/README.md describes them.

Rotorcraft logs (.tlog and .bin) are flights from the mission start, as a real log
runs: (parked before arming,) armed and idle on the ground, take-off, then the
mission's first legs, long enough for the horizontal manoeuvres that tell a
quadcopter from a helicopter (a hover mission has none: README, limits).
Fixed-wing missions have no ground phase (hand launch at a few metres), so their
.tlog starts at a random phase and their .bin logs keep the best of a few
random-phase candidates after a parked stretch.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sim.autopilot.rotor_missions import GROUND_Z
from sim.mavlink.dataflash_writer import VARIANTS, write_dataflash
from sim.mavlink.encoder import declared_mav_type, encode_stream
from sim.mavlink.fleet import FlownVehicle, fly_fleet, mav_type_name
from sim.mavlink.tlog_writer import write_tlog

START_UNIX = 1_765_000_000.0  # 2025-12-06 05:46:40 UTC: fixed, so files are byte-for-byte reproducible
TLOG_SECONDS = 90.0
TLOG_RATE = 10.0
MULTI_SECONDS = 60.0
BIN_SECONDS = 15.0  # fixed-wing .bin flights
ROTOR_BIN_SECONDS = 45.0  # rotorcraft .bin flights from the mission start: idle (0.5-8 s), take-off, mission
GROUND_BEFORE, GROUND_AFTER = 3.0, 2.0
BIN_CANDIDATES = 48
BIN_RATES = {"att_rate": 10.0, "ekf_rate": 10.0, "imu_rate": 25.0}

# (file name, class, DataFlash variant)
BIN_FILES = (
    ("quadcopter.bin", "quadcopter", "xkf1-timeus"),
    ("fixed-wing.bin", "fixed-wing", "xkf1-timeus"),
    ("helicopter.bin", "helicopter", "xkf1-timeus"),
    ("quadcopter-nkf1.bin", "quadcopter", "nkf1-timeus"),
    ("helicopter-ekf1.bin", "helicopter", "ekf1-timeus"),
    ("fixed-wing-ekf1-timems.bin", "fixed-wing", "ekf1-timems"),
)


def fly(kind_counts: list[tuple[str, int]], family: str, seconds: float, seed: int,
        rate: float = TLOG_RATE, start: str = "random", first_sysid: int = 1) -> list[FlownVehicle]:
    return fly_fleet(kind_counts, family=family, duration=seconds, position_rate=rate, attitude_rate=rate,
                     declare="true", seed=seed, sim_rate=50.0, start=start, first_sysid=first_sysid)


def rotor_start(kind: str, family: str) -> str:
    """Rotorcraft missions are logged from the ground; fixed-wing ones (hand launch) from a random phase."""
    return "beginning" if family == "missions" and kind != "fixed-wing" else "random"


def bin_flight(kind: str, family: str, seed: int) -> tuple[FlownVehicle, np.ndarray, str]:
    """The flight of one .bin log, its states as the log holds them, and how it starts.

    Rotorcraft missions fly from the beginning, parked on the ground; the log's EKF origin is
    on the ground where the vehicle stands (z = 0 parked, as the writer's stretch before
    arming), so the simulator's centre-of-mass height GROUND_Z is taken off. Other flights
    (fixed-wing, or the paper family) start at a random phase in the air: of a few candidates
    keep the one that starts lowest and slowest (the smallest step from the parked stretch)."""
    if family == "missions" and kind != "fixed-wing":
        (f,) = fly([(kind, 1)], family, ROTOR_BIN_SECONDS, seed, start="beginning")
        states = f.states.copy()
        states[:, 2] -= GROUND_Z
        idle = float(f.time[np.argmax(np.any(states[:, 3:6] != 0.0, axis=1))])
        return f, states, f"flight from the mission start: armed and idle on the ground for {idle:.1f} s, take-off"
    candidates = fly([(kind, BIN_CANDIDATES)], family, BIN_SECONDS, seed)
    f = min(candidates, key=lambda c: abs(c.states[0, 2]) + 0.05 * np.abs(c.states[0, 3:6]).sum())
    return f, f.states, f"flight starts at z = {f.states[0, 2]:.1f} m"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("logs"))
    ap.add_argument("--family", default="missions", help="scenario family (missions or paper)")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    classes = ("quadcopter", "fixed-wing", "helicopter")
    written: list[tuple[Path, str]] = []

    for i, kind in enumerate(classes):
        (f,) = fly([(kind, 1)], args.family, TLOG_SECONDS, args.seed + i, start=rotor_start(kind, args.family))
        path = out / f"{kind}.tlog"
        write_tlog(path, encode_stream([f.vehicle]), start_unix=START_UNIX)
        written.append((path, f"sysid 1 {kind} ({f.scenario}), {TLOG_SECONDS:g} s at {TLOG_RATE:g} Hz"))

    # the two rotorcraft from the ground, the fixed-wing in the air; system ids 1, 2 and 3
    quad, heli = fly([("quadcopter", 1), ("helicopter", 1)], args.family, MULTI_SECONDS, args.seed + 10,
                     start=rotor_start("quadcopter", args.family))
    heli.vehicle.sysid = 3
    fleet = [quad, *fly([("fixed-wing", 1)], args.family, MULTI_SECONDS, args.seed + 11, first_sysid=2), heli]
    spoofer = fleet[1].vehicle
    spoofer.declared_type = declared_mav_type(spoofer.kind, "spoof", np.random.default_rng(args.seed))
    path = out / "three-vehicles-spoof.tlog"
    write_tlog(path, encode_stream([f.vehicle for f in fleet]), start_unix=START_UNIX)
    who = "; ".join(f"sysid {f.vehicle.sysid} {f.vehicle.kind} declares {mav_type_name(f.vehicle.declared_type)}"
                    for f in fleet)
    written.append((path, who))

    for j, (name, kind, variant) in enumerate(BIN_FILES):
        # The log is parked on the ground (z = 0, still) before arming; park after landing only if
        # the flight ends on the ground (within 1 m), so the log never jumps down from altitude.
        f, states, how = bin_flight(kind, args.family, args.seed + 20 + j)
        after = GROUND_AFTER if abs(states[-1, 2]) < 1.0 else 0.0
        path = out / name
        info = write_dataflash(path, f.time, states, kind, variant, ground_before=GROUND_BEFORE,
                               ground_after=after, **BIN_RATES)
        parked = f"parked {GROUND_BEFORE:g} s before arming" + (f" and {after:g} s after" if after else "")
        written.append((path, f"{kind} ({f.scenario}), {f.time[-1] + f.time[1]:.0f} s, {variant}, "
                              f"{VARIANTS[variant].ekf}, '{info.firmware}'; {parked}; {how}"))

    total = 0
    rows = []
    for path, what in written:
        size = path.stat().st_size
        total += size
        rows.append((path.name, size, what))
        print(f"{path}  {size / 1024:6.1f} KB  {what}")
    print(f"total {total / 1024:.1f} KB, family {args.family}, seed {args.seed}")
    write_readme(out / "README.md", rows, args.family, args.seed, total)


def write_readme(path: Path, rows: list[tuple[str, int, str]], family: str, seed: int, total: int) -> None:
    """logs/README.md: what each sample file holds and how to make it again."""
    cmd = "python scripts/make_sample_logs.py" + ("" if family == "missions" else f" --family {family}") + (
        "" if seed == 2026 else f" --seed {seed}")
    lines = [
        "# Sample logs",
        "",
        "Small logs made by the simulator (nothing here comes from a real vehicle), for tests,",
        "examples and trying `mavclass label`. Regenerate them all (byte for byte, with the same simulator code) with:",
        "",
        "```",
        cmd,
        "```",
        "",
        f"Scenario family `{family}`, seed {seed}; `.tlog` records are stamped from "
        f"UNIX time {START_UNIX:.0f} s.",
        "",
        f"- `.tlog`: MAVLink 2 HEARTBEAT (1 Hz, MAV_AUTOPILOT_ARDUPILOTMEGA), LOCAL_POSITION_NED and "
        f"ATTITUDE at {TLOG_RATE:g} Hz each with 10% timing jitter; every vehicle component 1 with its own "
        "time_boot_ms. Rotorcraft fly from the mission start (armed and idle on the ground, take-off, the "
        "first legs); fixed-wing from a random phase of the mission.",
        f"- `.bin`: ArduPilot DataFlash, the vehicle parked on the ground (z = 0, still, level) for "
        f"{GROUND_BEFORE:g} s before arming, then the flight (and, if it ends on the ground, "
        f"{GROUND_AFTER:g} s parked after landing). Rotorcraft logs hold {ROTOR_BIN_SECONDS:g} s from the "
        "mission start, with no step anywhere: armed and idle on the ground (exactly still, so a window "
        "entirely on the ground is static and labelled `ambiguous`), take-off, climb and the mission's first legs; the log's EKF origin is on the "
        "ground where the vehicle stands. Fixed-wing missions have no ground phase (hand launch), so their "
        f"logs hold {BIN_SECONDS:g} s from a random phase of the mission, the lowest and slowest start of "
        f"{BIN_CANDIDATES} candidates, and step from the parked state to the flight's first state (the table "
        "gives its height); windows across that step are not physical. ATT "
        f"{BIN_RATES['att_rate']:g} Hz, EKF {BIN_RATES['ekf_rate']:g} Hz, IMU (and RATE) "
        f"{BIN_RATES['imu_rate']:g} Hz. Layouts (`variant`) are described in "
        "`sim/mavlink/dataflash_writer.py`: `xkf1-timeus` (EKF3, two cores, TimeUS, float ATT, UNIT/FMTU), "
        "`nkf1-timeus` (EKF2, two cores), `ekf1-timeus` (EKF1, one core), `ekf1-timems` (EKF1, TimeMS, MSG "
        "without time).",
        "",
        "| file | size | holds |",
        "|---|---:|---|",
    ]
    lines += [f"| `{name}` | {size / 1024:.1f} KB | {what} |" for name, size, what in rows]
    lines += ["", f"Total {total / 1024:.0f} KB.", ""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
