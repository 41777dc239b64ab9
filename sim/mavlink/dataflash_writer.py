"""ArduPilot DataFlash ``.bin`` logs of a simulated flight, in the layouts of several firmware generations.

Real ``.bin`` logs differ by firmware version (DESIGN.md); the reader must
accept all of them, so this writer can produce each layout on purpose. A log
is a stream of records ``0xA3 0x95 <type id> <payload>``; FMT records (type
128, FMT describing itself first) declare every other record's name, struct
format and column names, which is how pymavlink's DFReader decodes them.

Variants (``VARIANTS``; field lists are in ``_layout``):

===============  ======  ====================  ===========  =====================================
variant          time    position / velocity   attitude     firmware MSG (copter / plane)
===============  ======  ====================  ===========  =====================================
``xkf1-timeus``  TimeUS  XKF1, C = 0 and 1     ATT floats   "ArduCopter V4.3.7" / "ArduPlane V4.3.7"
``nkf1-timeus``  TimeUS  NKF1, C = 0 and 1     ATT c / C    "ArduCopter V4.0.7" / "ArduPlane V4.0.9"
``ekf1-timeus``  TimeUS  EKF1, no core field   ATT c / C    "APM:Copter V3.4" / "ArduPlane V3.5.0"
``ekf1-timems``  TimeMS  EKF1, no core field   ATT c / C    "ArduCopter V3.2.1" / "ArduPlane V3.1.2"
===============  ======  ====================  ===========  =====================================

All: ATT Roll, Pitch, Yaw in degrees (Yaw 0..360; ``c`` / ``C`` are int16 /
uint16 centidegrees that DFReader scales back to degrees), EKF PN PE PD (m),
VN VE VD (m/s) and Roll/Pitch/Yaw (deg), IMU GyrX GyrY GyrZ (rad/s, body FRD)
and AccX AccY AccZ (specific force, m/s^2), RATE R P Y (deg/s) in the
``timeus`` variants, a firmware MSG (copters add "Frame: QUAD" or
"Frame: HELI"), EV armed / disarmed (TimeUS variants). The two newest
layouts also carry UNIT / MULT / FMTU metadata, which marks C (EKF core) and
I (IMU instance) as instance fields, so DFReader keeps ``XKF1[0]`` and
``XKF1[1]`` apart in its ``messages`` table, as with a real log. Core 1 of the
two-core variants reads like core 0 plus a small offset (+0.05 m in
position, +0.01 m/s in velocity), so a reader that mixes cores is caught.
With ``ground_before`` / ``ground_after`` the log holds the vehicle parked
(z = 0, still, level) before arming and after landing.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from .schedule import interpolate_states

HEAD = b"\xa3\x95"
FMT_TYPE = 128
GRAVITY = 9.80665
CORE1_POS_OFFSET = 0.05  # m, added to PN PE PD of core 1
CORE1_VEL_OFFSET = 0.01  # m/s, added to VN VE VD of core 1

# DataFlash format character -> (struct code, scale applied before packing)
_CHARS: dict[str, tuple[str, float | None]] = {
    "b": ("b", None), "B": ("B", None), "h": ("h", None), "H": ("H", None),
    "i": ("i", None), "I": ("I", None), "f": ("f", None), "d": ("d", None),
    "q": ("q", None), "Q": ("Q", None), "n": ("4s", None), "N": ("16s", None),
    "Z": ("64s", None), "c": ("h", 100.0), "C": ("H", 100.0), "e": ("i", 100.0),
    "E": ("I", 100.0), "L": ("i", 1e7), "M": ("b", None),
}
_INT_RANGE = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
              "i": (-(2**31), 2**31 - 1), "I": (0, 2**32 - 1), "q": (-(2**63), 2**63 - 1),
              "Q": (0, 2**64 - 1)}


@dataclass(frozen=True)
class LogFormat:
    """One DataFlash message type: id, 4-char name, format string and column names."""

    type_id: int
    name: str
    fmt: str
    columns: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.fmt) != len(self.columns) or len(self.name) > 4 or len(self.fmt) > 16:
            raise ValueError(f"bad DataFlash format {self.name}")

    @property
    def _struct(self) -> struct.Struct:
        return struct.Struct("<" + "".join(_CHARS[c][0] for c in self.fmt))

    @property
    def length(self) -> int:
        """Record length including the 3-byte header, as FMT declares it."""
        return 3 + self._struct.size

    def pack(self, values: Sequence[object]) -> bytes:
        """One record: header, type id, then the values packed (scaled, rounded, clipped as the format says)."""
        out = []
        for c, v in zip(self.fmt, values, strict=True):
            code, scale = _CHARS[c]
            if code.endswith("s"):
                raw = v.encode("ascii") if isinstance(v, str) else bytes(v)
                out.append(raw)
                continue
            if code in ("f", "d"):
                out.append(float(v))
                continue
            x = float(v) * scale if scale else float(v)
            lo, hi = _INT_RANGE[code]
            out.append(int(min(max(round(x), lo), hi)))
        return HEAD + bytes([self.type_id]) + self._struct.pack(*out)


FMT_FORMAT = LogFormat(FMT_TYPE, "FMT", "BBnNZ", ("Type", "Length", "Name", "Format", "Columns"))


def fmt_record(f: LogFormat) -> bytes:
    """The FMT record that declares ``f``."""
    return FMT_FORMAT.pack([f.type_id, f.length, f.name, f.fmt, ",".join(f.columns)])


# Units and multipliers of the newer layouts (UNIT / MULT / FMTU records, as ArduPilot 3.6+ writes them);
# '#' in a UnitIds string marks the instance field (EKF core C, IMU instance I) for DFReader.
UNITS: dict[str, str] = {"s": "s", "#": "instance", "d": "deg", "h": "degheading", "m": "m", "n": "m/s",
                         "k": "deg/s", "E": "rad/s", "o": "m/s/s", "-": ""}
MULTS: dict[str, float] = {"-": 0.0, "0": 1.0, "B": 1e-2, "F": 1e-6, "C": 1e-3}
_FMTU_IDS: dict[str, tuple[str, str]] = {  # name -> (UnitIds, MultIds) for the TimeUS layouts
    "ATT": ("sddddhh---", "F000000---"),
    "XKF1": ("s#ddhnnnnmmmkkk", "F-BBB0000000BBB"),
    "NKF1": ("s#ddhnnnnmmmkkk", "F-BBB0000000BBB"),
    "IMU": ("s#EEEooo", "F-000000"),
    "RATE": ("skkkkkk", "F000000"),
}


@dataclass(frozen=True)
class Variant:
    """One firmware generation's log layout (see the module docstring)."""

    name: str
    time_field: str  # "TimeUS" or "TimeMS"
    ekf: str  # "XKF1", "NKF1" or "EKF1"
    cores: int  # EKF cores logged (core field C present when > 1)
    float_att: bool  # ATT angles as float degrees (else c / C centidegrees)
    rate_msg: bool  # RATE (deg/s) present
    firmware: dict[str, str]  # "copter" / "plane" -> MSG text
    att_rate: float
    ekf_rate: float
    imu_rate: float
    units: bool = False  # UNIT / MULT / FMTU metadata (marks C and I as instance fields)


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("xkf1-timeus", "TimeUS", "XKF1", 2, True, True,
                {"copter": "ArduCopter V4.3.7 (3b7b33c0)", "plane": "ArduPlane V4.3.7 (3b7b33c0)"},
                25.0, 25.0, 50.0, units=True),
        Variant("nkf1-timeus", "TimeUS", "NKF1", 2, False, True,
                {"copter": "ArduCopter V4.0.7 (0bb18a15)", "plane": "ArduPlane V4.0.9 (d6cb7b7c)"},
                25.0, 25.0, 50.0, units=True),
        Variant("ekf1-timeus", "TimeUS", "EKF1", 1, False, False,
                {"copter": "APM:Copter V3.4 (a0bd7c0f)", "plane": "ArduPlane V3.5.0 (5dd8a0c3)"},
                10.0, 10.0, 25.0),
        Variant("ekf1-timems", "TimeMS", "EKF1", 1, False, False,
                {"copter": "ArduCopter V3.2.1 (36b405fb)", "plane": "ArduPlane V3.1.2 (c71ae4f4)"},
                10.0, 10.0, 25.0),
    )
}

# simulator class -> (firmware family, frame line or None)
KINDS: dict[str, tuple[str, str | None]] = {
    "quadcopter": ("copter", "Frame: QUAD"),
    "helicopter": ("copter", "Frame: HELI"),
    "fixed-wing": ("plane", None),
}


def _layout(v: Variant) -> dict[str, LogFormat]:
    """The message formats of a variant, keyed by name (type ids as in a real log: small integers)."""
    tf = v.time_field
    tc = "Q" if tf == "TimeUS" else "I"
    ang, yaw = ("ff", "f") if v.float_att else ("cc", "C")
    core_c, core_f = (("C",), "B") if v.cores > 1 else ((), "")
    fmts = [
        LogFormat(1, "PARM", tc + "Nf", (tf, "Name", "Value")),
        # old firmware logged MSG without a time field
        LogFormat(2, "MSG", "QZ", ("TimeUS", "Message")) if tf == "TimeUS" else LogFormat(2, "MSG", "Z", ("Message",)),
        LogFormat(3, "EV", tc + "B", (tf, "Id")),
        LogFormat(4, "ATT", tc + ang[0] * 2 + ang[1] * 2 + yaw * 2 + "ff" + ("B" if v.cores > 1 else ""),
                  (tf, "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw", "ErrRP", "ErrYaw",
                   *(("AEKF",) if v.cores > 1 else ()))),
        LogFormat(5, v.ekf, tc + core_f + "ccCfff" + ("f" if v.ekf != "EKF1" else "") + "fffccc",
                  (tf, *core_c, "Roll", "Pitch", "Yaw", "VN", "VE", "VD",
                   *(("dPD",) if v.ekf != "EKF1" else ()), "PN", "PE", "PD", "GX", "GY", "GZ")),
        LogFormat(6, "IMU", tc + ("B" if tf == "TimeUS" else "") + "ffffff",
                  (tf, *(("I",) if tf == "TimeUS" else ()), "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")),
    ]
    if v.rate_msg:
        fmts.append(LogFormat(7, "RATE", tc + "ffffff",
                              (tf, "RDes", "R", "PDes", "P", "YDes", "Y")))
    if v.units:
        fmts += [LogFormat(8, "UNIT", "QbZ", ("TimeUS", "Id", "Label")),
                 LogFormat(9, "MULT", "Qbd", ("TimeUS", "Id", "Mult")),
                 LogFormat(10, "FMTU", "QBNN", ("TimeUS", "FmtType", "UnitIds", "MultIds"))]
    return {f.name: f for f in fmts}


@dataclass
class DataflashInfo:
    """What :func:`write_dataflash` wrote, so tests and readers know the truth to compare with.

    A record at trajectory time ``t`` has time field ``start_us + t * 1e6``
    (µs; TimeMS variants store that divided by 1000, rounded down).
    """

    path: Path
    variant: str
    kind: str
    firmware: str
    start_us: int
    messages: dict[str, int] = field(default_factory=dict)
    formats: dict[str, LogFormat] = field(default_factory=dict)
    time: np.ndarray | None = None  # the (possibly extended with ground stretches) trajectory time grid
    states: np.ndarray | None = None  # the states on that grid


def _with_ground(time: np.ndarray, states: np.ndarray, before: float, after: float) -> tuple[np.ndarray, np.ndarray]:
    """The trajectory with parked stretches (x, y kept, z = 0, still, level, yaw kept) added before and after."""
    dt = float(np.median(np.diff(time)))
    parts_t, parts_x = [], []
    if before > 0:
        n = max(int(round(before / dt)), 1)
        t = time[0] - dt * np.arange(n, 0, -1)
        parked = np.zeros((n, 12))
        parked[:, 0:2], parked[:, 8] = states[0, 0:2], states[0, 8]
        parts_t.append(t)
        parts_x.append(parked)
    parts_t.append(time)
    parts_x.append(states)
    if after > 0:
        n = max(int(round(after / dt)), 1)
        t = time[-1] + dt * np.arange(1, n + 1)
        parked = np.zeros((n, 12))
        parked[:, 0:2], parked[:, 8] = states[-1, 0:2], states[-1, 8]
        parts_t.append(t)
        parts_x.append(parked)
    return np.concatenate(parts_t), np.concatenate(parts_x)


def _specific_force(time: np.ndarray, states: np.ndarray, t: np.ndarray, att: np.ndarray) -> np.ndarray:
    """Accelerometer reading (body FRD, m/s^2): R^T (a - g) with a from the velocity's time derivative."""
    acc = np.gradient(states[:, 3:6], time, axis=0)
    a = np.stack([np.interp(t, time, acc[:, k]) for k in range(3)], axis=1)
    a[:, 2] -= GRAVITY
    cr, sr = np.cos(att[:, 0]), np.sin(att[:, 0])
    cp, sp = np.cos(att[:, 1]), np.sin(att[:, 1])
    cy, sy = np.cos(att[:, 2]), np.sin(att[:, 2])
    # rows of R^T (NED -> body), ZYX Euler angles
    r1 = np.stack([cp * cy, cp * sy, -sp], axis=1)
    r2 = np.stack([sr * sp * cy - cr * sy, sr * sp * sy + cr * cy, sr * cp], axis=1)
    r3 = np.stack([cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp], axis=1)
    return np.stack([(r1 * a).sum(1), (r2 * a).sum(1), (r3 * a).sum(1)], axis=1)


def _grid(t0: float, t1: float, rate: float, phase: float) -> np.ndarray:
    period = 1.0 / rate
    return t0 + phase * period + period * np.arange(int(np.floor((t1 - t0) * rate - phase)) + 1)


def write_dataflash(
    path: str | Path,
    time: np.ndarray,
    states: np.ndarray,
    kind: str,
    variant: str = "xkf1-timeus",
    *,
    ground_before: float = 0.0,
    ground_after: float = 0.0,
    boot_us: int = 4_000_000,
    att_rate: float | None = None,
    ekf_rate: float | None = None,
    imu_rate: float | None = None,
    with_imu: bool = True,
) -> DataflashInfo:
    """Write the ``.bin`` log an ArduPilot flying ``states`` (T, 12) at ``time`` (T,) s would have written.

    ``kind`` is the simulator class ("quadcopter", "fixed-wing",
    "helicopter"); ``variant`` one of :data:`VARIANTS`. Records are
    interpolated from the trajectory at their own times (regular grids per
    message at the variant's rates unless given). Trajectory time ``time[0]``
    is ``boot_us + ground_before`` after boot. ``with_imu=False`` leaves body
    rates to RATE only (variants with RATE).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown DataFlash variant {variant!r}; known: {', '.join(VARIANTS)}")
    if kind not in KINDS:
        raise ValueError(f"unknown vehicle class {kind!r}; known: {', '.join(KINDS)}")
    v = VARIANTS[variant]
    if not with_imu and not v.rate_msg:
        raise ValueError(f"variant {variant} has no RATE: body rates need IMU")
    time = np.asarray(time, dtype=np.float64)
    states = np.asarray(states, dtype=np.float64)
    if time.ndim != 1 or time.size < 2 or states.shape != (time.size, 12):
        raise ValueError(f"need time (T,) and states (T, 12); got {time.shape}, {states.shape}")
    family, frame = KINDS[kind]
    firmware = v.firmware[family]
    fmts = _layout(v)
    ext_t, ext_x = _with_ground(time, states, ground_before, ground_after)
    start_us = int(boot_us + round(ground_before * 1e6) - round(time[0] * 1e6))
    t0, t1 = float(ext_t[0]), float(ext_t[-1])

    def stamp(t: float) -> int:
        us = start_us + int(round(t * 1e6))
        return us if v.time_field == "TimeUS" else us // 1000

    records: list[tuple[float, int, bytes]] = []  # (time, order, bytes)
    counts: dict[str, int] = {}

    def add(name: str, t: float, order: int, values: Sequence[object]) -> None:
        f = fmts[name]
        timed = f.columns[0] in ("TimeUS", "TimeMS")
        records.append((t, order, f.pack([stamp(t), *values] if timed else list(values))))
        counts[name] = counts.get(name, 0) + 1

    # header: units metadata, firmware and frame text, a parameter, at the first instant
    if v.units:
        for uid, label in UNITS.items():
            add("UNIT", t0, -3, [ord(uid), label])
        for mid, mult in MULTS.items():
            add("MULT", t0, -2, [ord(mid), mult])
        for name, (unit_ids, mult_ids) in _FMTU_IDS.items():
            if name in fmts:
                add("FMTU", t0, -1, [fmts[name].type_id, unit_ids, mult_ids])
    add("MSG", t0, 0, [firmware])
    if frame:
        add("MSG", t0, 1, [frame])
    if family == "copter" and v.time_field == "TimeUS":
        add("PARM", t0, 2, ["FRAME_CLASS", 6.0 if kind == "helicopter" else 1.0])
    if v.time_field == "TimeUS":
        add("EV", float(time[0]), 3, [10])  # ARMED
        add("EV", float(time[-1]), 3, [11])  # DISARMED

    def angles_deg(att: np.ndarray) -> np.ndarray:
        d = np.degrees(att[:, 0:3])
        d[:, 2] %= 360.0
        return d

    aekf = [{"XKF1": 3, "NKF1": 2}[v.ekf]] if v.cores > 1 else []  # active EKF type
    t_att = _grid(t0, t1, att_rate or v.att_rate, 0.0)
    att = interpolate_states(ext_t, ext_x, t_att, slice(6, 12))
    for t, (r, p, y) in zip(t_att.tolist(), angles_deg(att).tolist(), strict=True):
        add("ATT", t, 4, [r, r, p, p, y, y, 0.0, 0.0, *aekf])

    t_ekf = _grid(t0, t1, ekf_rate or v.ekf_rate, 0.3)
    ekf = interpolate_states(ext_t, ext_x, t_ekf)
    deg = angles_deg(ekf[:, 6:9])
    for core in range(v.cores):
        dp, dv = core * CORE1_POS_OFFSET, core * CORE1_VEL_OFFSET
        for t, e, a in zip(t_ekf.tolist(), ekf.tolist(), deg.tolist(), strict=True):
            vel = [e[3] + dv, e[4] + dv, e[5] + dv]
            pos = [e[0] + dp, e[1] + dp, e[2] + dp]
            row = ([core] if v.cores > 1 else []) + a + vel + ([vel[2]] if v.ekf != "EKF1" else []) + pos + [0, 0, 0]
            add(v.ekf, t, 5 + core, row)

    t_imu = _grid(t0, t1, imu_rate or v.imu_rate, 0.6)
    imu = interpolate_states(ext_t, ext_x, t_imu)
    if with_imu:
        acc = _specific_force(ext_t, ext_x, t_imu, imu[:, 6:9])
        inst = [0] if v.time_field == "TimeUS" else []
        for t, g, f in zip(t_imu.tolist(), imu[:, 9:12].tolist(), acc.tolist(), strict=True):
            add("IMU", t, 7, inst + g + f)
    if v.rate_msg:
        rates = np.degrees(imu[:, 9:12])
        for t, (p, q, r) in zip(t_imu.tolist(), rates.tolist(), strict=True):
            add("RATE", t, 8, [p, p, q, q, r, r])

    records.sort(key=lambda rec: (rec[0], rec[1]))
    path = Path(path)
    with atomic_write(path, "wb") as fh:  # a failing write leaves the previous log in place, not half of one
        fh.write(fmt_record(FMT_FORMAT))
        for f in fmts.values():
            fh.write(fmt_record(f))
        for _, _, rec in records:
            fh.write(rec)
    return DataflashInfo(path=path, variant=variant, kind=kind, firmware=firmware, start_us=start_us,
                         messages=counts, formats=fmts, time=ext_t, states=ext_x)
