"""``mavclass sim``: simulated vehicles send their MAVLink telemetry to a ground station (thin wrapper)."""

from __future__ import annotations

import errno
import math
import threading

import click

from mavclass.cli.options import OutputPath, check_signing_key, check_wind, wind_option, wrote

DECLARE_CHOICES = ("true", "generic", "spoof")
DISK_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}  # a failed --record, not link


def _duration(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    if value is not None and not value > 0:
        raise click.BadParameter("must be > 0 (leave it out, or give inf, to fly until Ctrl-C)")
    return None if value is None or math.isinf(value) else value


@click.command("sim")
@click.option("--vehicles", default="quadcopter:1,fixed-wing:1,helicopter:1", show_default=True,
              help="CLASS:COUNT,... (classes: quadcopter, fixed-wing, helicopter).")
@click.option("--to", "to", default="udpout:127.0.0.1:14550", show_default=True,
              help="Any pymavlink connection string to send to.")
@click.option("--family", default="missions", show_default=True, help="Scenario family: missions or paper.")
@click.option("--duration", type=float, default=None, callback=_duration,
              help="Seconds of flight; default (or inf): until Ctrl-C, vehicles getting new missions as they finish.")
@click.option("--start", type=click.Choice(("beginning", "random")), default="beginning", show_default=True,
              help="beginning: missions start on the ground (a rotorcraft idles, then takes off); random: join "
                   "each mission at a random point (after a 3-s warm-up, so the first packet comes later).")
@click.option("--position-rate", default=25.0, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="LOCAL_POSITION_NED rate (Hz).")
@click.option("--attitude-rate", default=25.0, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="ATTITUDE rate (Hz).")
@click.option("--speed", default=1.0, show_default=True,
              help="1 = real time, 10 = ten times faster (if the machine keeps up), 0 = as fast as possible.")
@click.option("--declare", type=click.Choice(DECLARE_CHOICES), default="true", show_default=True,
              help="HEARTBEAT type: the true one, MAV_TYPE_GENERIC, or a wrong class (spoof).")
@click.option("--autopilot", type=click.Choice(("ardupilotmega", "generic")), default="ardupilotmega",
              show_default=True, help="HEARTBEAT.autopilot: MAV_AUTOPILOT_ARDUPILOTMEGA or _GENERIC.")
@click.option("--record", type=OutputPath(writable=True, dash=False), default=None,
              help="Also write everything sent to this .tlog, stamped with the simulated time.")
@click.option("--seed", default=0, show_default=True, help="Random seed (trajectories, timing, ids).")
@click.option("--signing-key", default=None, metavar="KEY", callback=check_signing_key,
              help="MAVLink 2 signing: sign every packet (and the --record copy) with this key "
                   "(64 hex characters: the raw key; anything else: a passphrase, hashed with SHA-256).")
@wind_option
def sim(vehicles: str, to: str, family: str, duration: float | None, start: str, position_rate: float,
        attitude_rate: float, speed: float, declare: str, autopilot: str, record: str | None, seed: int,
        signing_key: str | None, wind: str | None) -> None:
    """Simulate vehicles and stream their MAVLink telemetry (HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE).

    Each vehicle is its own MAVLink 2 system (ids 1..N, component 1). The flight is simulated a
    second ahead of sending, so telemetry starts at once and a flight can be endless.
    """
    from sim.mavlink.fleet import mav_type_name, parse_vehicles
    from sim.mavlink.live_fleet import StreamingFleet
    from sim.mavlink.run import Progress, run_stoppable, sent_line
    from sim.mavlink.streamer import SimClock, StreamStats, open_output, stream_fleet
    from sim.mavlink.tlog_writer import TlogRecorder
    from sim.scenarios import FAMILIES

    if speed < 0:
        raise click.BadParameter("must be >= 0", param_hint="--speed")
    if family not in FAMILIES:
        raise click.BadParameter(f"unknown family {family!r}; known: {', '.join(FAMILIES)}", param_hint="--family")
    check_wind([family], wind)
    try:
        spec = parse_vehicles(vehicles)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--vehicles") from None
    try:
        sink = open_output(to)
    except Exception as exc:  # pymavlink raises many kinds for bad connection strings
        raise click.BadParameter(f"cannot open {to!r}: {exc}", param_hint="--to") from None
    raw_file = type(sink).__name__ == "mavlogfile"  # a plain path: say so, it may be a mistyped link
    link = sink  # a udpin: server sends only to a peer that wrote to it first (pymavlink's last_address)
    clock = SimClock()
    try:
        recorder = TlogRecorder(record, clock=clock) if record else None
    except OSError as exc:
        raise click.ClickException(f"cannot write {record}: {exc.strerror or exc}") from None
    if signing_key is not None:  # sign on the way out; the recording gets the same signed packets
        from mavclass.telemetry.signing import SigningSink

        sink, recorder = SigningSink(sink, signing_key, also=(recorder,) if recorder else ()), None
    length = "until Ctrl-C" if duration is None else f"{duration:g} s"
    click.echo(f"flying {sum(n for _, n in spec)} vehicles ({family}, {length})...", err=True)
    try:
        fleet = StreamingFleet(spec, family, duration, position_rate, attitude_rate, declare, seed,
                               autopilot=autopilot, start=start, wind=wind)
    except (RuntimeError, ValueError) as exc:  # e.g. a scenario family not available yet
        raise click.ClickException(str(exc)) from None
    for v, scenario in zip(fleet.vehicles, fleet.scenarios, strict=True):
        click.echo(f"sysid {v.sysid:3d}  {v.kind:<11s}  declares {mav_type_name(v.declared_type)}  ({scenario})")
    pace = "as fast as possible" if speed == 0 else f"{speed:g}x real time"
    target = f"the file {to} (raw MAVLink bytes: no link scheme such as udpout: given)" if raw_file else to
    if getattr(link, "udp_server", False):
        target += (" (a udpin: link waits for a peer: nothing is sent until a program writes to it; "
                   "to send to a listener use udpout:HOST:PORT)")
    what = "telemetry until Ctrl-C" if duration is None else f"{duration:g} s of telemetry"
    click.echo(f"sending {what} to {target}, {pace}" + (f", recording {record}" if record else "")
               + (", signed (MAVLink 2)" if signing_key is not None else ""))
    stop, stats = threading.Event(), StreamStats()
    progress = Progress(stats, duration)
    try:
        result, error = run_stoppable(lambda: stream_fleet(fleet, sink, speed, stop, stats=stats, clock=clock,
                                                           recorder=recorder), stop, progress.tick)
    finally:
        progress.close()
        if hasattr(sink, "close"):
            sink.close()
    if stop.is_set():
        click.echo("stopped")
    if result is None:
        if record and error is not None and getattr(error, "errno", None) in DISK_ERRNOS:  # the link has its own
            raise click.ClickException(f"cannot write {record}: {error.strerror or error}")
        raise click.ClickException("streaming failed" + (f": {type(error).__name__}: {error}" if error else ""))
    click.echo(sent_line(stats, len(fleet.vehicles), to, link, record))
    if record:
        wrote(record)
