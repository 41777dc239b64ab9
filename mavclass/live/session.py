"""One listening session (``mavclass listen`` and ``demo``): open the link, run the monitor loop,
write JSON lines and the table, always close and flush; signal handling for a clean stop."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import IO, Any

from mavclass.live.monitor import Monitor, run_monitor
from mavclass.live.opening import (  # re-exported: opened before the heavy imports by listen
    ListenConfig,
    ListenError,
    OpenedLink,
    WaitingLine,
    free_udp_port,
    open_link,
)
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


def run_listen(cfg: ListenConfig, classifier: Any, stop: threading.Event | None = None,
               stdout: IO[str] | None = None, console: Any = None,
               on_status: Callable[[VehicleStatus], None] | None = None, view: Any = None,
               opened: OpenedLink | None = None) -> Monitor:
    """Open the link, classify until done, write JSON lines / the table; always close and flush.

    ``opened``: the link already open (:func:`mavclass.live.opening.open_link`, before the model was
    loaded: ``listen`` binds its port first); ``classifier`` may then be a zero-argument loader, called
    once the link is open and the waiting line said.

    ``view`` (the web page, :class:`mavclass.web.view.LiveView`) gets every fresh status
    (``on_status``) and ``publish(monitor)`` every ``view.tick`` s from this loop."""
    import sys

    stdout = stdout or sys.stdout
    run_stop = stop or threading.Event()
    replay_thread = None
    replay_stop = threading.Event()
    opened = opened or open_link(cfg)
    link, port, switch = opened.link, opened.replay_port, opened.switch
    out_file = None
    display = None
    try:
        if callable(classifier) and not hasattr(classifier, "predict"):  # a loader: the port is open now
            classifier = classifier()
        replayed: dict[str, float] = {}
        # a replay is judged on its own clock, every refresh s of the log whatever its speed
        monitor = Monitor(link, classifier, cfg.window, cfg.refresh, request_streams=cfg.request_streams,
                          data_clock=bool(cfg.replay))
        wake = threading.Event() if cfg.replay else None
        if cfg.replay:
            after_step = _judged_step(link, monitor, wake, replay_stop)
            replay_thread = threading.Thread(
                target=lambda: replayed.update(replay_tlog(cfg.replay, "127.0.0.1", port, cfg.speed, replay_stop,
                                                           step=cfg.refresh, after_step=after_step)),
                name="mavclass-replay", daemon=True)
            replay_thread.start()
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

        waiting = opened.waiting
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
                    tick=view.tick if view is not None else 1.0, wake=wake)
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


STEP_BARRIER_S = 2.0  # the most a replay step waits for the link to handle what was sent
STEP_POLL_S = 10.0  # ... and for the monitor to judge it (then the replay goes on regardless)


def _judged_step(link: Any, monitor: Monitor, wake: threading.Event, stop: threading.Event) -> Callable[[int], None]:
    """A replay's handshake: after each step the link handles what was sent, then a poll that started
    after that judges it (bounded waits: a stuck listener slows the replay, never stops it)."""
    def after_step(sent: int) -> None:
        deadline = time.monotonic() + STEP_BARRIER_S
        while getattr(link, "datagrams", sent) < sent and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.001)
        started = monitor.polls_started
        wake.set()
        monitor.wait_for_poll(started, STEP_POLL_S)

    return after_step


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


__all__ = ["ListenConfig", "ListenError", "OpenedLink", "WaitingLine", "free_udp_port", "open_link", "run_listen",
           "stop_on_signals"]
