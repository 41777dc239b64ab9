"""One listening session (``mavclass listen`` and ``demo``): open the link, run the monitor loop,
write JSON lines and the table, always close and flush; signal handling for a clean stop."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

from mavclass.live.monitor import Monitor, run_monitor
from mavclass.live.replay import replay_tlog
from mavclass.live.status import JsonLineSink, VehicleStatus
from mavclass.outputs.atomic import with_parent


def _silence_stdout() -> None:
    """After a closed pipe, point stdout at /dev/null so the interpreter's last flush stays quiet."""
    import os
    import sys

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


class ListenError(RuntimeError):
    """The link could not be opened (bad connection string, port in use, no such device)."""


@dataclass
class ListenConfig:
    """Options of one listening session (``mavclass listen`` and ``mavclass demo``)."""

    connection: str = "udpin:0.0.0.0:14550"
    window: float | None = None
    duration: float | None = None
    refresh: float = 0.5
    json_stdout: bool = False
    out: str | None = None
    record: str | None = None
    replay: str | None = None
    speed: float = 1.0
    table: bool = True
    title: str = "mavclass listen"
    request_streams: bool = True
    signing_key: str | None = None  # MAVLink 2 signing: reject unsigned / wrongly signed packets
    max_vehicles: int | None = None  # cap of the link's vehicle table (None: the link's default)
    forward: tuple[str, ...] = ()  # connections every received packet is passed on to, unchanged
    say: Callable[[str], None] | None = None  # where the "waiting for telemetry" lines go (default: stderr)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody uses right now (bind to port 0 and ask)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def run_listen(cfg: ListenConfig, classifier: Any, stop: threading.Event | None = None,
               stdout: IO[str] | None = None, console: Any = None,
               on_status: Callable[[VehicleStatus], None] | None = None, view: Any = None) -> Monitor:
    """Open the link, classify until done, write JSON lines / the table; always close and flush.

    ``view`` (the web page, :class:`mavclass.web.view.LiveView`) gets every fresh status
    (``on_status``) and ``publish(monitor)`` every ``view.tick`` s from this loop."""
    import sys

    from mavclass.telemetry.live import LiveLink

    stdout = stdout or sys.stdout
    run_stop = stop or threading.Event()
    connection = cfg.connection
    replay_thread = None
    replay_stop = threading.Event()
    if cfg.replay:
        port = free_udp_port()
        connection = f"udpin:127.0.0.1:{port}"
    options: dict[str, Any] = {}
    if cfg.record:
        options["record"] = cfg.record
    if cfg.signing_key:
        options["signing_key"] = cfg.signing_key
    if cfg.max_vehicles:
        options["max_vehicles"] = cfg.max_vehicles
    say = cfg.say or _say_stderr
    switch = sys.getswitchinterval()  # restored at the end (a session in a longer-lived process)
    if cfg.forward:
        from mavclass.telemetry.forwarding import FORWARD_SWITCH_INTERVAL_S, Forwarder

        try:
            options["forwarder"] = Forwarder(cfg.forward, warn=say)
        except Exception as exc:  # noqa: BLE001 - a bad string, or a serial device that will not open
            raise ListenError(f"cannot forward: {exc}") from None
        # the reader thread forwards as soon as it holds the GIL: a shorter switch interval bounds how
        # long the classifying loop can keep it (Python's default 5 ms would be the forwarding latency)
        sys.setswitchinterval(min(switch, FORWARD_SWITCH_INTERVAL_S))
    try:
        link = LiveLink(connection, **options)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises many kinds for a bad string / port / device
        sys.setswitchinterval(switch)
        if "forwarder" in options:
            options["forwarder"].close()
        raise ListenError(f"cannot open {cfg.connection!r}: {type(exc).__name__}: {exc}") from None
    out_file = None
    display = None
    try:
        replayed: dict[str, float] = {}
        if cfg.replay:
            replay_thread = threading.Thread(
                target=lambda: replayed.update(replay_tlog(cfg.replay, "127.0.0.1", port, cfg.speed, replay_stop)),
                name="mavclass-replay", daemon=True)
            replay_thread.start()
        monitor = Monitor(link, classifier, cfg.window, cfg.refresh, request_streams=cfg.request_streams)
        streams: list[IO[str]] = []
        if cfg.json_stdout:
            streams.append(stdout)
        if cfg.out:
            try:
                out_file = open(with_parent(cfg.out), "a", encoding="utf-8")  # noqa: SIM115 - closed in finally
            except OSError as exc:
                raise ListenError(f"cannot open {cfg.out!r} for the JSON lines: {exc.strerror or exc}") from None
            streams.append(out_file)
        sink = JsonLineSink(streams)

        bad_cache: list[Any] = [0.0, {}]  # (monotonic time, counters): one link query per poll, not per line

        def emit(st: VehicleStatus) -> None:
            if sink.open:
                if time.monotonic() - bad_cache[0] > 0.2:
                    bad_cache[:] = [time.monotonic(), monitor.bad_packets()]
                sink.write(st, bad_cache[1])
                if not sink.open:  # every output is gone: nothing left to do
                    run_stop.set()
            if on_status is not None:
                on_status(st)
            if view is not None:
                view.on_status(st)

        waiting = None if cfg.replay else WaitingLine(link, cfg.connection, say)
        on_tick = waiting.check if waiting is not None else None
        if cfg.table and not cfg.json_stdout:
            from mavclass.live.table import LiveDisplay

            display = LiveDisplay(console, monitor.class_names, monitor.window_seconds, cfg.title)
            display.start()
            on_tick = display.update  # the table shows who is heard; the line is said once, before it

        until = None
        if replay_thread is not None:
            done_at: list[float] = []

            def until() -> bool:  # replay finished and the link had a moment to drain
                if replay_thread.is_alive():
                    return False
                if not done_at:
                    done_at.append(time.monotonic())
                return time.monotonic() - done_at[0] > 0.5

        if view is not None:
            on_tick = _with_view(on_tick, view)
        run_monitor(monitor, cfg.duration, run_stop, emit, on_tick, until=until,
                    tick=view.tick if view is not None else 1.0)
        if replay_thread is not None and not replay_thread.is_alive() and not replayed.get("packets"):
            raise ListenError(f"{cfg.replay}: no MAVLink packets found (not a .tlog telemetry log?)")
        if sink.broken_pipe and stdout is sys.stdout:
            _silence_stdout()
        if sink.errors:
            raise ListenError("writing JSON lines failed: " + "; ".join(sink.errors))
        return monitor
    finally:
        sys.setswitchinterval(switch)
        replay_stop.set()
        if display is not None:
            display.stop()
        link.stop()
        if out_file is not None:
            out_file.close()
        try:
            stdout.flush()
        except (OSError, ValueError):
            pass


def _with_view(on_tick: Callable[[Any], None] | None, view: Any) -> Callable[[Any], None]:
    """The loop's tick with the web page published at every call; the table and the waiting line
    keep their own pace of one a second."""
    last = [-1e9]

    def tick(monitor: Any) -> None:
        view.publish(monitor)
        if on_tick is not None and time.monotonic() - last[0] >= 0.95:
            last[0] = time.monotonic()
            on_tick(monitor)

    return tick


def _say_stderr(text: str) -> None:
    import sys

    print(f"mavclass: {text}", file=sys.stderr, flush=True)


class WaitingLine:
    """"waiting for telemetry on CONNECTION ..." on stderr (never stdout: ``--json`` keeps it for JSON),
    said at once and again every ``every`` s until the first vehicle heartbeat, which is then named."""

    def __init__(self, link: Any, connection: str, say: Callable[[str], None], every: float = 15.0) -> None:
        self.link, self.connection, self.say, self.every = link, connection, say, every
        self.heard = False
        self._start = time.monotonic()
        self._next = self._start + every
        say(f"waiting for telemetry on {connection} ...")

    def check(self, monitor: Any = None) -> None:
        """Called about once a second by the loop; cheap once the first heartbeat is in."""
        if self.heard:
            return
        declared = [k for k, t in self.link.snapshot(last_seconds=0.0).items()
                    if getattr(t, "mav_type", None) is not None]
        if declared:
            self.heard = True
            self.say(f"heartbeat from system {min(declared)[0]} on {self.connection}")
        elif time.monotonic() >= self._next:
            self._next += self.every
            self.say(f"still waiting for telemetry on {self.connection} ({time.monotonic() - self._start:.0f} s)")


class stop_on_signals:
    """Context manager: SIGINT (Ctrl-C) and SIGTERM set ``stop`` instead of killing mid-write.

    The loop then ends at its next check, runs its last pass and the callers'
    ``finally`` blocks flush and close everything. A second Ctrl-C interrupts
    at once. Outside the main thread (signals unavailable) it does nothing.
    """

    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        import signal

        if self.stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.stop.set()

    def __enter__(self) -> stop_on_signals:
        import signal

        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    self._old[sig] = signal.signal(sig, self._handle)
                except (ValueError, OSError):
                    pass
        return self

    def __exit__(self, *exc: object) -> None:
        import signal

        for sig, old in self._old.items():
            try:
                signal.signal(sig, old)
            except (ValueError, OSError):
                pass
