"""``mavclass demo``: the simulator and the live classifier on 127.0.0.1, one command, no setup.

One vehicle of each class declares its true type, and one more declares a
false one (a spoofer), so the table shows both agreement and a MISMATCH.
"""

from __future__ import annotations

import click

from .options import check_signing_key


def _positive(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    if value is not None and not value > 0:
        raise click.BadParameter("must be > 0")
    return value


def build_demo_fleet(vehicles: str, spoof: str | None, duration: float, seed: int) -> list:
    """Honest vehicles (``vehicles`` spec, true types) plus one spoofer of class ``spoof``.

    All are flown in one call (one batch per class: the flying is what takes
    time); the spoofer is the last vehicle of its class, given a false type.
    """
    import dataclasses

    import numpy as np

    from sim.mavlink.encoder import declared_mav_type
    from sim.mavlink.fleet import fly_fleet, parse_vehicles

    spec = parse_vehicles(vehicles)
    if spoof:
        (kind, _), = parse_vehicles(spoof)
        counts = dict(spec)
        counts[kind] = counts.get(kind, 0) + 1
        spec = list(counts.items())
    fleet = fly_fleet(spec, "missions", duration, declare="true", seed=seed)
    if spoof:
        i = max(j for j, f in enumerate(fleet) if f.vehicle.kind == kind)
        false_type = declared_mav_type(kind, "spoof", np.random.default_rng(seed))
        fleet[i] = dataclasses.replace(fleet[i], vehicle=dataclasses.replace(fleet[i].vehicle, declared_type=false_type))
    return fleet


@click.command()
@click.option("--duration", type=float, default=60.0, show_default=True, callback=_positive, help="Seconds to run.")
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="UDP port on 127.0.0.1 (0: a free one).")
@click.option("--vehicles", default="quadcopter:1,fixed-wing:1,helicopter:1", show_default=True,
              help="Honest vehicles, CLASS:COUNT,...")
@click.option("--spoof", default="fixed-wing", show_default=True,
              help="Class of the extra vehicle that declares a false type ('' for none).")
@click.option("--speed", type=float, default=1.0, show_default=True, callback=_positive,
              help="Simulation pace (times real time).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None)
@click.option("--json", "json_stdout", is_flag=True, help="JSON lines instead of the table.")
@click.option("--signing-key", default=None, metavar="KEY", callback=check_signing_key,
              help="MAVLink 2 signing on both sides: the simulator signs every packet, the listener "
                   "accepts only packets signed with this key (64 hex digits, or a passphrase hashed with SHA-256).")
def demo(duration: float, port: int, vehicles: str, spoof: str, speed: float, seed: int,
         model: str | None, json_stdout: bool, signing_key: str | None) -> None:
    """Simulated vehicles (one spoofing its type) and the live classifier, on 127.0.0.1, for about a minute."""
    from sim.mavlink.fleet import mav_type_name
    from sim.mavlink.streamer import start_streaming

    from ..session import ListenConfig, ListenError, free_udp_port, run_listen, stop_on_signals
    from .listen_cmd import load_classifier

    classifier = load_classifier(model)
    port = port or free_udp_port()
    click.echo(f"sim: flying {duration * speed + 5.0:g} s of closed-loop missions (takes a few seconds)...", err=True)
    try:
        # a little more flight than listening time, so the table never shows the end of telemetry
        fleet = build_demo_fleet(vehicles, spoof or None, duration * speed + 5.0, seed)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    for f in fleet:
        v = f.vehicle
        click.echo(f"sim: sysid {v.sysid}  {v.kind:<11s} declares {mav_type_name(v.declared_type)}", err=True)
    signed = ", signed" if signing_key is not None else ""
    cfg = ListenConfig(connection=f"udpin:127.0.0.1:{port}", duration=duration, json_stdout=json_stdout,
                       title=f"mavclass demo (udp 127.0.0.1:{port}, {duration:g} s{signed})", request_streams=False,
                       signing_key=signing_key)
    out = f"udpout:127.0.0.1:{port}"
    if signing_key is not None:
        from sim.mavlink.streamer import open_output

        from ..telemetry.signing import SigningSink

        out = SigningSink(open_output(out), signing_key)
    thread, stop, _ = start_streaming([f.vehicle for f in fleet], out, speed)
    try:
        with stop_on_signals(stop):
            run_listen(cfg, classifier, stop=stop)
    except ListenError as exc:
        raise click.ClickException(str(exc)) from None
    finally:
        stop.set()
        thread.join(timeout=5)
