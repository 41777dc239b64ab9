"""Running a stream from a command: a worker thread, Ctrl-C / SIGTERM as a stop, a progress line.

Why a thread and signal handlers rather than KeyboardInterrupt: an exception
landing inside ``Thread.join`` can leave the worker looking finished while it
is still closing its recording; the handlers only set the stop event.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, TextIO, TypeVar

from .streamer import StreamStats

T = TypeVar("T")


def _stop_on_signals(stop: threading.Event) -> Callable[[], None]:
    """SIGINT and SIGTERM set ``stop``; returns a function restoring the previous handlers."""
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


def run_stoppable(work: Callable[[], T], stop: threading.Event, tick: Callable[[], None] | None = None,
                  every: float = 0.2) -> tuple[T | None, BaseException | None]:
    """Run ``work`` in a daemon thread until it returns; Ctrl-C and SIGTERM set ``stop``.

    ``tick`` is called from this thread every ``every`` s (a progress display). Returns
    (result, None) or (None, the exception ``work`` raised).
    """
    result: list[Any] = []
    errors: list[BaseException] = []
    done = threading.Event()

    def run() -> None:
        try:
            result.append(work())
        except Exception as exc:  # reported by the caller as one line
            errors.append(exc)
        finally:
            done.set()

    worker = threading.Thread(target=run, name="mavclass-sim", daemon=True)
    restore = _stop_on_signals(stop)
    worker.start()
    try:
        while not done.wait(every):
            if tick is not None:
                tick()
    except KeyboardInterrupt:  # only if the handlers could not be installed
        stop.set()
        done.wait(10.0)
    finally:
        restore()
    return (result[0] if result else None), (errors[0] if errors else None)


class Progress:
    """A one-line progress display on stderr (tqdm) while a stream runs, only on a terminal."""

    def __init__(self, stats: StreamStats, duration: float | None, stream: TextIO | None = None) -> None:
        self.stats = stats
        stream = stream or sys.stderr
        self.bar = None
        if getattr(stream, "isatty", lambda: False)():
            from tqdm import tqdm

            fmt = ("{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:g} s flown [{elapsed}<{remaining}]" if duration
                   else "{desc}: {n:.1f} s flown [{elapsed}]")
            self.bar = tqdm(total=duration, file=stream, dynamic_ncols=True, leave=False, bar_format=fmt)

    def tick(self) -> None:
        """Show the flight time covered, packets sent and how far the stream runs behind its pace."""
        if self.bar is None:
            return
        s = self.stats
        self.bar.set_description_str(f"{s.packets} packets" + (f", {s.behind:.1f} s behind" if s.behind > 0.5 else ""),
                                     refresh=False)
        self.bar.n = round(s.sim_seconds, 1)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def sent_line(stats: Any, vehicles: int, to: str, link: Any, record: str | None = None) -> str:
    """The last line of ``sim``: what was sent where. A ``udpin:`` link sends only to a peer that wrote
    to it first (pymavlink keeps it as ``last_address``): without one, nothing was sent, and it says so."""
    behind = (f"; {stats.behind:.1f} s behind the pace asked (the simulation could not keep up)"
              if stats.behind > 1.0 else "")
    recorded = f"; recorded {record}" if record else ""
    flight = f"{stats.sim_seconds:.1f} s of flight in {stats.wall_seconds:.1f} s"
    peer = getattr(link, "last_address", None) if getattr(link, "udp_server", False) else None
    if getattr(link, "udp_server", False) and peer is None:
        return (f"sent nothing: no peer ever wrote to {to}, so its {stats.packets} packets went nowhere "
                f"({vehicles} vehicles, {flight}); to send to a listener use udpout:HOST:PORT{recorded}{behind}")
    to_peer = f" to the peer {peer[0]}:{peer[1]}" if peer else ""
    return (f"sent {stats.packets} packets ({stats.bytes} bytes) from {vehicles} vehicles, {flight}"
            f"{to_peer}{recorded}{behind}")
