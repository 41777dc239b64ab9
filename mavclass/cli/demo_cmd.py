"""``mavclass demo``: the simulator and the live classifier on 127.0.0.1, one command, no setup.

One vehicle of each class declares its true type, and one more declares a
false one (a spoofer), so the table shows both agreement and a MISMATCH. The
simulator streams as it flies (:mod:`sim.mavlink.live_fleet`), so the first
rows appear within seconds; every option is checked before anything starts.
"""

from __future__ import annotations

import threading

import click

from mavclass.cli.options import check_signing_key, positive
from mavclass.cli.web_options import TILES_HELP, WEB_HELP


def __getattr__(name: str):
    if name == "build_demo_fleet":  # the demo's vehicles flown in full, for tests (sim imported on use only)
        from sim.mavlink.demo_fleet import build_demo_fleet

        return build_demo_fleet
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _check_port(port: int) -> int:
    """The port, or a free one for 0; a busy port is a usage error now, not after the simulation."""
    import socket

    from mavclass.live.session import free_udp_port

    if port == 0:
        return free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise click.BadParameter(f"UDP port {port} on 127.0.0.1 is busy ({exc.strerror or exc})",
                                     param_hint="--port") from None
    return port


@click.command()
@click.option("--duration", type=float, default=60.0, show_default=True, callback=positive,
              help="Seconds to run (of flight divided by --speed; longer if the machine cannot keep up).")
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="UDP port on 127.0.0.1 (0: a free one).")
@click.option("--vehicles", default="quadcopter:1,fixed-wing:1,helicopter:1", show_default=True,
              help="Honest vehicles, CLASS:COUNT,...")
@click.option("--spoof", default="fixed-wing", show_default=True,
              help="Class of the extra vehicle that declares a false type ('' for none).")
@click.option("--speed", type=float, default=1.0, show_default=True, callback=positive,
              help="Simulation pace (times real time, as far as the machine keeps up).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the simulated missions (the same seed flies the same demo).")
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Model file (default: the shipped model).")
@click.option("--json", "json_stdout", is_flag=True, help="JSON lines instead of the table.")
@click.option("--signing-key", default=None, metavar="KEY", callback=check_signing_key,
              help="MAVLink 2 signing on both sides: the simulator signs every packet, the listener "
                   "accepts only packets signed with this key (64 hex digits, or a passphrase hashed with SHA-256).")
@click.option("--web", default=None, metavar="[HOST:]PORT", help=WEB_HELP)
@click.option("--tiles", default=None, metavar="URL", help=TILES_HELP)
def demo(duration: float, port: int, vehicles: str, spoof: str, speed: float, seed: int,
         model: str | None, json_stdout: bool, signing_key: str | None, web: str | None, tiles: str | None) -> None:
    """Simulated vehicles (one spoofing its type) and the live classifier, on 127.0.0.1, for about a minute."""
    from mavclass.cli.listen_cmd import load_classifier
    from mavclass.cli.web_options import check_web, open_view
    from mavclass.live.session import ListenConfig, ListenError, run_listen, stop_on_signals
    from sim.mavlink.demo_fleet import demo_spec, fly_demo
    from sim.mavlink.streamer import open_output

    for hint, extra in (("--vehicles", None), ("--spoof", spoof or None)):
        try:
            spec, spoof_kind = demo_spec(vehicles, extra)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint=hint) from None
    check_web(web, tiles)
    port = _check_port(port)
    out = open_output(f"udpout:127.0.0.1:{port}")
    if signing_key is not None:
        from mavclass.telemetry.signing import SigningSink

        out = SigningSink(out, signing_key)
    # the simulator sets up (its warm-up) while the model loads, and sends once the listener is up
    stop, ready, errors = threading.Event(), threading.Event(), []
    thread = threading.Thread(target=fly_demo, args=(spec, spoof_kind, duration * speed, speed, seed, out, stop, errors,
                                                     lambda line: click.echo(line, err=True)),
                              kwargs={"ready": ready}, name="mavclass-demo-sim", daemon=True)
    thread.start()
    signed = ", signed" if signing_key is not None else ""
    cfg = ListenConfig(connection=f"udpin:127.0.0.1:{port}", duration=None, json_stdout=json_stdout,
                       title=f"mavclass demo (udp 127.0.0.1:{port}, {duration:g} s{signed})", request_streams=False,
                       signing_key=signing_key)
    view = None
    try:
        classifier = load_classifier(model)
        view = open_view(web, tiles, classifier, cfg.title, cfg.connection)
        ready.set()  # the link opens within milliseconds: the first packets are not lost
        with stop_on_signals(stop):
            run_listen(cfg, classifier, stop=stop, view=view)
    except ListenError as exc:
        raise click.ClickException(str(exc)) from None
    finally:
        stop.set()
        thread.join(timeout=5)
        if view is not None:
            view.close()
    if errors:
        raise click.ClickException(f"the simulator failed: {type(errors[0]).__name__}: {errors[0]}")

