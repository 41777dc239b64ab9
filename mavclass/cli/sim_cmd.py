"""``mavclass sim``: simulated vehicles send their MAVLink telemetry to a ground station (thin wrapper)."""

from __future__ import annotations

import errno
import signal
import threading
from collections.abc import Callable

import click

from .options import OutputPath, check_signing_key, check_wind, wind_option, wrote

DECLARE_CHOICES = ("true", "generic", "spoof")


DISK_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}  # a failed --record, not link


def _stop_on_signals(stop: threading.Event) -> Callable[[], None]:
    """Ctrl-C (SIGINT) and SIGTERM set ``stop`` so the stream ends and the recording is closed.

    Handlers, not KeyboardInterrupt: an exception landing inside ``Thread.join`` can leave the
    thread looking finished while it is still closing files. Returns a function restoring the
    previous handlers.
    """
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    except ValueError:  # not the main thread (e.g. invoked from a test runner thread)
        pass

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return restore


def _positive(ctx: click.Context, param: click.Parameter, value: float) -> float:
    if value is not None and not value > 0:
        raise click.BadParameter("must be > 0")
    return value


@click.command("sim")
@click.option("--vehicles", default="quadcopter:1,fixed-wing:1,helicopter:1", show_default=True,
              help="CLASS:COUNT,... (classes: quadcopter, fixed-wing, helicopter).")
@click.option("--to", "to", default="udpout:127.0.0.1:14550", show_default=True,
              help="Any pymavlink connection string to send to.")
@click.option("--family", default="missions", show_default=True, help="Scenario family: missions or paper.")
@click.option("--duration", default=60.0, show_default=True, callback=_positive, help="Seconds of flight.")
@click.option("--position-rate", default=25.0, show_default=True, callback=_positive,
              help="LOCAL_POSITION_NED rate (Hz).")
@click.option("--attitude-rate", default=25.0, show_default=True, callback=_positive,
              help="ATTITUDE rate (Hz).")
@click.option("--speed", default=1.0, show_default=True,
              help="1 = real time, 10 = ten times faster, 0 = as fast as possible.")
@click.option("--declare", type=click.Choice(DECLARE_CHOICES), default="true", show_default=True,
              help="HEARTBEAT type: the true one, MAV_TYPE_GENERIC, or a wrong class (spoof).")
@click.option("--autopilot", type=click.Choice(("ardupilotmega", "generic")), default="ardupilotmega",
              show_default=True, help="HEARTBEAT.autopilot: MAV_AUTOPILOT_ARDUPILOTMEGA or _GENERIC.")
@click.option("--record", type=OutputPath(writable=True, dash=False), default=None,
              help="Also write everything sent to this .tlog.")
@click.option("--seed", default=0, show_default=True, help="Random seed (trajectories, timing, ids).")
@click.option("--signing-key", default=None, metavar="KEY", callback=check_signing_key,
              help="MAVLink 2 signing: sign every packet (and the --record copy) with this key "
                   "(64 hex characters: the raw key; anything else: a passphrase, hashed with SHA-256).")
@wind_option
def sim(vehicles: str, to: str, family: str, duration: float, position_rate: float, attitude_rate: float,
        speed: float, declare: str, autopilot: str, record: str | None, seed: int, signing_key: str | None,
        wind: str | None) -> None:
    """Simulate vehicles and stream their MAVLink telemetry (HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE).

    Each vehicle is its own MAVLink 2 system (ids 1..N, component 1).
    """
    from sim.mavlink.fleet import fly_fleet, mav_type_name, parse_vehicles
    from sim.mavlink.streamer import open_output, stream_vehicles
    from sim.scenarios import FAMILIES

    if speed < 0:
        raise click.BadParameter("must be >= 0", param_hint="--speed")
    if family not in FAMILIES:
        raise click.BadParameter(f"unknown family {family!r}; known: {', '.join(FAMILIES)}",
                                 param_hint="--family")
    check_wind([family], wind)
    try:
        spec = parse_vehicles(vehicles)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--vehicles") from None
    try:
        sink = open_output(to)
    except Exception as exc:  # pymavlink raises many kinds for bad connection strings
        raise click.BadParameter(f"cannot open {to!r}: {exc}", param_hint="--to") from None
    from pymavlink import mavutil

    raw_file = isinstance(sink, mavutil.mavlogfile)  # a plain path: say so, it may be a mistyped link
    stream_record = record
    if signing_key is not None:  # sign on the way out; the recording gets the same signed packets
        from mavclass.telemetry.signing import SigningSink
        from sim.mavlink.tlog_writer import TlogRecorder

        try:
            recorder = TlogRecorder(record) if record else None
        except OSError as exc:
            raise click.ClickException(f"cannot write {record}: {exc.strerror or exc}") from None
        sink = SigningSink(sink, signing_key, also=(recorder,) if recorder else ())
        stream_record = None
    n_total = sum(n for _, n in spec)
    click.echo(f"simulating {n_total} vehicles ({family}, {duration:g} s)...", err=True)
    try:
        fleet = fly_fleet(spec, family, duration, position_rate, attitude_rate, declare, seed,
                          autopilot=autopilot, wind=wind)
    except RuntimeError as exc:  # e.g. a scenario family not available yet
        raise click.ClickException(str(exc)) from None
    for f in fleet:
        v = f.vehicle
        click.echo(f"sysid {v.sysid:3d}  {v.kind:<11s}  declares {mav_type_name(v.declared_type)}"
                   f"  ({f.scenario})")
    pace = "as fast as possible" if speed == 0 else f"{speed:g}x real time"
    target = (f"the file {to} (raw MAVLink bytes: no link scheme such as udpout: given)"
              if raw_file else to)
    click.echo(f"sending {duration:g} s of telemetry to {target}, {pace}" + (f", recording {record}" if record else "")
               + (", signed (MAVLink 2)" if signing_key is not None else ""))
    stop, done = threading.Event(), threading.Event()
    result: list = []
    errors: list[BaseException] = []

    def run() -> None:
        try:
            result.append(stream_vehicles([f.vehicle for f in fleet], sink, speed, stop, stream_record))
        except Exception as exc:  # reported below as a one-line error, not a thread traceback
            errors.append(exc)
        finally:
            done.set()

    worker = threading.Thread(target=run, name="mavclass-sim", daemon=True)
    restore = _stop_on_signals(stop)
    worker.start()
    try:
        while not done.wait(0.2):
            pass
    except KeyboardInterrupt:  # only if the handlers could not be installed
        stop.set()
        done.wait(10.0)
    finally:
        restore()
        if hasattr(sink, "close"):
            sink.close()
    if stop.is_set():
        click.echo("stopped")
    if not result:
        if record and errors and getattr(errors[0], "errno", None) in DISK_ERRNOS:  # the link has its own
            raise click.ClickException(f"cannot write {record}: {errors[0].strerror or errors[0]}")
        reason = f": {type(errors[0]).__name__}: {errors[0]}" if errors else ""
        raise click.ClickException(f"streaming failed{reason}")
    stats = result[0]
    click.echo(f"sent {stats.packets} packets ({stats.bytes} bytes) from {len(fleet)} vehicles, "
               f"{stats.sim_seconds:.1f} s of flight in {stats.wall_seconds:.1f} s"
               + (f"; recorded {record}" if record else ""))
    if record:
        wrote(record)
