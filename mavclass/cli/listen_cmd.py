"""``mavclass listen [CONNECTION]``: thin wrapper over :func:`mavclass.live.session.run_listen`."""

from __future__ import annotations

from pathlib import Path

import click

from mavclass.cli.options import OutputPath, positive, speed_option, wrote
from mavclass.cli.web_options import TILES_HELP, WEB_HELP, check_web, open_view


def load_classifier(model: str | None, threads: int | None = 1):  # -> Classifier (torch imported only here)
    """The classifier, or a one-line error naming the model file (never a traceback).

    Live use gets one torch thread: small batches gain nothing from two, and on a
    busy 2-core machine a second thread spin-waiting against the packet reader
    made a 20-window batch 10x slower (measured 580 ms vs 33 ms).
    """
    from mavclass.model.classifier import Classifier
    from mavclass.model.modelfile import ModelFileError

    try:
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
        return Classifier.load(model, threads=threads)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    except (OSError, ValueError, RuntimeError) as exc:
        raise click.ClickException(f"cannot load model {model or '(default)'}: {exc}") from None


@click.command()
@click.argument("connection", required=False, default="udpin:0.0.0.0:14550")
@click.option("--replay", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Replay a .tlog through the live path instead of listening.")
@click.option("--speed", type=float, default=1.0, show_default=True, callback=speed_option,
              help="Pace of a --replay (times real time; 0: as fast as possible, as for sim).")
@click.option("--json", "json_stdout", is_flag=True, help="One JSON object per line per vehicle update on stdout (no table).")
@click.option("--out", type=OutputPath(dash=False, appends=True), default=None,
              help="Append the JSON lines to this file (flushed per line).")
@click.option("--record", type=OutputPath(dash=False), default=None, help="Keep the raw telemetry in this .tlog.")
@click.option("--model", type=click.Path(dir_okay=False), default=None, help="Model file (default: the shipped model).")
@click.option("--window", type=float, default=None, callback=positive, help="Window seconds (default: the model's).")
@click.option("--refresh", type=float, default=0.5, show_default=True, callback=positive,
              help="Seconds between re-evaluations of one vehicle (of the log's own time in a --replay, "
                   "which slows down rather than judge less often).")
@click.option("--duration", type=float, default=None, callback=positive, help="Stop after this many seconds.")
@click.option("--no-request", is_flag=True, help="Do not ask autopilots for stream rates (SET_MESSAGE_INTERVAL).")
@click.option("--signing-key", default=None, metavar="KEY",
              help="MAVLink 2 signing key: unsigned and wrongly signed packets are rejected and counted.")
@click.option("--max-vehicles", type=click.IntRange(1, 65536), default=None,
              help="Cap on tracked vehicles (the stalest is evicted).")
@click.option("--forward", multiple=True, metavar="CONNECTION",
              help="Pass every packet received on, unchanged, to this connection (udpout:HOST:PORT, "
                   "tcp:HOST:PORT, serial device); repeatable. E.g. a ground station on udpout:127.0.0.1:14551.")
@click.option("--web", default=None, metavar="[HOST:]PORT", help=WEB_HELP)
@click.option("--tiles", default=None, metavar="URL", help=TILES_HELP)
def listen(connection: str, replay: str | None, speed: float, json_stdout: bool, out: str | None,
           record: str | None, model: str | None, window: float | None, refresh: float,
           duration: float | None, no_request: bool, signing_key: str | None, max_vehicles: int | None,
           forward: tuple[str, ...], web: str | None, tiles: str | None) -> None:
    """Classify live MAVLink vehicles (default: udpin:0.0.0.0:14550, where vehicles send to a GCS).

    CONNECTION: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, a serial device
    (/dev/ttyUSB0[,BAUD]) or a .tlog file. Ctrl-C stops cleanly with everything written.
    """
    import threading

    from mavclass.live.opening import (  # light: no model, no scipy
        ListenConfig,
        ListenError,
        open_link,
    )
    from mavclass.telemetry.connection import (
        ConnectionStringError,
        check_connection,
        check_replay_file,
    )

    try:
        for text, is_forward in ((connection, False), *((f, True) for f in forward)):
            check_connection(text, forward=is_forward)
        if replay is not None:
            check_replay_file(replay)
    except ConnectionStringError as exc:  # one line and exit 2, as click does for a bad option
        click.echo(f"Error: {exc}", err=True)
        raise SystemExit(2) from None
    ctx = click.get_current_context()
    if replay is None and ctx.get_parameter_source("speed") == click.core.ParameterSource.COMMANDLINE:
        raise click.BadParameter("only a replay has a speed (give --replay FILE.tlog)", param_hint="--speed")
    check_web(web, tiles)
    if model is not None and not Path(model).is_file():
        raise click.ClickException(f"model file not found: {model}")
    cfg = ListenConfig(connection=connection, window=window, duration=duration, refresh=refresh,
                       json_stdout=json_stdout, out=out, record=record, replay=replay, speed=speed,
                       request_streams=not no_request, signing_key=signing_key, max_vehicles=max_vehicles,
                       forward=tuple(forward))
    # the port first, then the model: packets sent while the model loads wait in the socket (item 13)
    try:
        opened = open_link(cfg)
    except ListenError as exc:
        raise click.ClickException(str(exc)) from None
    view = None
    try:
        from mavclass.live.session import run_listen, stop_on_signals

        # the web page needs the model's classes now; otherwise the session loads it once the link is open
        classifier = load_classifier(model) if web is not None else (lambda: load_classifier(model))
        view = open_view(web, tiles, classifier, f"mavclass listen ({connection})", connection)
    except BaseException:
        opened.close()
        raise
    stop = threading.Event()
    try:
        with stop_on_signals(stop):
            monitor = run_listen(cfg, classifier, stop=stop, view=view, opened=opened)
    except ListenError as exc:  # e.g. port in use, serial device missing, bad key
        raise click.ClickException(str(exc)) from None
    except OSError as exc:  # a late write failure (closing --out on a full disk): one line, not tracebacks
        name = exc.filename or " / ".join(p for p in (out, record) if p) or "output"
        raise click.ClickException(f"cannot write {name}: {exc.strerror or exc}") from None
    except KeyboardInterrupt:
        monitor = None
    finally:
        if view is not None:
            view.close()
    _say_written(monitor, out, record)


def _say_written(monitor, out: str | None, record: str | None) -> None:
    """Name each file written on stderr; a recording that lost packets to write errors (a full disk) is a
    one-line error and exit 1, not a silent gap."""
    lost = (monitor.bad_packets() if monitor is not None else {}).get("record_error", 0)
    if record and lost:
        raise click.ClickException(f"cannot write {record}: {lost} packet(s) not recorded (write errors)")
    for path in (out, record):
        if path:
            wrote(path)
