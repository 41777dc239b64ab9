"""One process-wide switch that keeps the log parsers' own prints (pymavlink's DFReader and its C
indexer, pyulog) off the tool's stdout and stderr while a log is read."""

from __future__ import annotations

import os


class _Quiet:
    """Silence DFReader's per-byte "bad header" messages on damaged logs.

    The Python reader prints them to ``sys.stderr`` (and some, such as "bad
    msg at offset", to ``sys.stdout``, where they would corrupt a command's
    JSON or CSV output) and pymavlink's C indexer (``dfindexer``) writes them
    to file descriptor 2, so all three are redirected while any log is being
    read, process-wide. Reentrant and thread-safe: readers in several threads
    (e.g. Dask worker threads) share one redirection, set up by the first to
    enter and undone by the last to leave, so nothing is restored to a
    redirected stream by mistake.
    """

    def __init__(self) -> None:
        import threading

        self._lock = threading.Lock()
        self._depth = 0
        self._saved: tuple = ()
        self._fd: int | None = None

    def __enter__(self) -> _Quiet:
        import io
        import sys

        with self._lock:
            self._depth += 1
            if self._depth > 1:
                return self
            self._saved = (sys.stderr, sys.stdout)
            for stream in self._saved:
                try:
                    stream.flush()
                except (AttributeError, OSError, ValueError):
                    pass
            try:
                self._fd = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
            except OSError:  # no file descriptor 2 (embedded, some test runners)
                self._fd = None
            sys.stderr = io.StringIO()
            sys.stdout = io.StringIO()
        return self

    def __exit__(self, *exc: object) -> None:
        import sys

        with self._lock:
            self._depth -= 1
            if self._depth > 0:
                return
            sys.stderr, sys.stdout = self._saved
            self._saved = ()
            if self._fd is not None:
                try:
                    os.dup2(self._fd, 2)
                finally:
                    os.close(self._fd)
                self._fd = None


_QUIET = _Quiet()


def _quiet() -> _Quiet:
    """The process-wide redirection of DFReader's output (a reentrant context manager)."""
    return _QUIET
