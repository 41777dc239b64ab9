"""Atomic file writing: an interrupted run never leaves half a file in place of a good one.

:func:`atomic_write` writes into a temporary file in the destination's own
folder (so the final rename never crosses file systems), flushes and
``fsync``s it, then ``os.replace``s it over the destination, which is atomic
on POSIX and Windows: readers see the old file or the new one, never a mix.
If the block raises (or the process is killed), the destination is untouched
and the temporary file is removed (or, after a kill, left as a hidden
``.NAME.*.tmp`` beside it). The final file gets the usual permissions
(those of the file it replaces, else 0666 minus the umask) rather than the
0600 of a temporary file.

Use it for whole-file outputs: model files, reports (CSV, JSON), ``.npz``
datasets, plots (``fig.savefig(f, format="png")`` on the yielded file).
Streams read while they grow (JSON lines, ``.tlog`` recordings) are
appended and flushed line by line instead.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

_MODES = {"w", "wt", "wb", "x", "xt", "xb"}


def _final_mode(path: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _fsync_dir(folder: Path) -> None:
    """Make the rename itself durable (POSIX); best effort elsewhere."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", *, encoding: str | None = "utf-8",
                 newline: str | None = None, fsync: bool = True, **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file to write ``path`` as a whole; it replaces ``path`` only if the block succeeds.

    ``mode`` is ``"w"`` / ``"wt"`` (text, default ``utf-8``) or ``"wb"``; ``"x"``
    modes refuse to replace an existing file (FileExistsError, checked at the
    start and again at the end). Missing parent folders are created.
    """
    if mode not in _MODES:
        raise ValueError(f"atomic_write mode must be one of {sorted(_MODES)}, got {mode!r}")
    path = Path(path)
    exclusive = mode.startswith("x")
    if exclusive and path.exists():
        raise FileExistsError(f"{path} exists")
    path.parent.mkdir(parents=True, exist_ok=True)
    binary = "b" in mode
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        f = os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": encoding, "newline": newline}),
                      **kwargs)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    try:
        with f:
            yield f
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.chmod(tmp, _final_mode(path))
        if exclusive:
            os.link(tmp, path)  # fails if someone created it meanwhile
            os.unlink(tmp)
        else:
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if fsync:
        _fsync_dir(path.parent)


def write_bytes_atomic(path: str | os.PathLike, data: bytes, fsync: bool = True) -> Path:
    """Replace ``path`` with ``data`` atomically; returns the path."""
    with atomic_write(path, "wb", fsync=fsync) as f:
        f.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8", newline: str | None = None,
                      fsync: bool = True) -> Path:
    """Replace ``path`` with ``text`` atomically; returns the path."""
    with atomic_write(path, "w", encoding=encoding, newline=newline, fsync=fsync) as f:
        f.write(text)
    return Path(path)


def with_parent(path: str | os.PathLike) -> Path:
    """``path`` after making the folder it goes in: output options may name a folder that is not there yet."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def save_figure_atomic(fig: Any, path: str | os.PathLike, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure so an interrupted run never leaves half a PNG in place of a good one."""
    fmt = savefig_kwargs.pop("format", None) or (Path(path).suffix.lstrip(".") or "png")
    with atomic_write(path, "wb", encoding=None) as f:
        fig.savefig(f, format=fmt, **savefig_kwargs)
    return Path(path)
