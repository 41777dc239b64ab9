"""Opening a DataFlash log with clean errors and no leaked handles (DFReader raises many kinds on
damaged files and can leave its file open)."""

from __future__ import annotations

import contextlib
import os
from typing import Any

from mavclass.telemetry.errors import TelemetryFileError, require_log_file
from mavclass.telemetry.quiet import _quiet


def _close_reader(reader: object) -> None:
    """Close a DFReader's mmap and file, each on its own, even if half-built or the mmap is still exported.

    ``DFReader.close`` closes the mmap first and stops if that raises (a
    buffer still exported from a traceback), leaving the file open.
    """
    for name in ("data_map", "filehandle"):
        handle = vars(reader).get(name)
        if handle is not None:
            with contextlib.suppress(Exception):
                handle.close()


def _construct(cls: type, path: str) -> Any:
    """``cls(path)``, closing what its constructor opened if it raises on a damaged log.

    DFReader opens the file first and parses it in ``__init__``; an exception
    there leaves no object to close, so the handle would leak until garbage
    collection (a ResourceWarning). Building the instance first keeps a
    reference to close.
    """
    reader = cls.__new__(cls)
    try:
        reader.__init__(path)
    except BaseException:
        _close_reader(reader)
        raise
    return reader


def open_dataflash(path: str | os.PathLike):
    """DFReader over a binary DataFlash log (or a text .log), with clean errors."""
    from pymavlink import DFReader

    p = str(path)
    require_log_file(p)
    try:
        with open(p, "rb") as f:
            head = f.read(8000)
        if not head.startswith(b"\xa3\x95"):
            if b"FMT," in head:
                return _construct(DFReader.DFReader_text, p)
            raise TelemetryFileError(f"{p}: not a DataFlash log (no 0xA3 0x95 record header at the start)")
        with _quiet():
            return _construct(DFReader.DFReader_binary, p)
    except TelemetryFileError:
        raise
    except Exception as exc:  # DFReader raises many kinds on damaged files
        raise TelemetryFileError(f"{p}: not a readable DataFlash log ({type(exc).__name__}: {exc})") from exc
