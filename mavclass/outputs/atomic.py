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

Only regular files (or new paths) are ever replaced. ``-`` is standard output;
a device, FIFO or socket, or a descriptor reached through ``/proc`` (such as
``/dev/stdout``) is opened and written in place (:func:`writes_through`): a
rename over ``/dev/full`` would, as root, swap the device for a plain file. A
symlink is followed and its target replaced: the link stays a link. A failed
write raises ``OSError`` naming the path.
"""

from __future__ import annotations

import contextlib
import io
import os
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator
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


STDOUT = "-"  # the output name meaning standard output
_LINK_HOPS = 40  # as the kernel's limit on symlink chains


def is_stdout(path: str | os.PathLike) -> bool:
    """``-`` names standard output, as in most command-line tools."""
    return os.fspath(path) == STDOUT


def _through_proc(path: str) -> bool:
    """Whether the symlink chain from ``path`` passes through ``/proc`` (``/dev/stdout`` -> ``/proc/self/fd/1``):
    that file is an open descriptor of someone's, to be written where it points, never renamed over."""
    p = os.path.abspath(path)
    for _ in range(_LINK_HOPS):
        if p.startswith(("/proc/", "/dev/fd/")):
            return True
        if not os.path.islink(p):
            return False
        p = os.path.normpath(os.path.join(os.path.dirname(p), os.readlink(p)))
    return True  # a loop: open() will say so


def writes_through(path: str | os.PathLike) -> bool:
    """True when ``path`` is opened and written in place rather than replaced: ``-``, anything that exists and
    is not a regular file (device, FIFO, socket, folder: open says why), or a descriptor under ``/proc``."""
    if is_stdout(path):
        return True
    try:
        st = os.stat(path)
    except OSError:  # new (or a dangling link): replaced, i.e. made
        return False
    return not stat.S_ISREG(st.st_mode) or _through_proc(os.fspath(path))


def replace_target(path: str | os.PathLike) -> Path:
    """The file an atomic write replaces: a symlink's final target (so the link stays a link), else ``path``."""
    return Path(os.path.realpath(path)) if os.path.islink(path) else Path(path)


def _stdout_stream(path: str | os.PathLike, binary: bool) -> IO[Any] | None:
    """Our own standard output when ``path`` is ``-`` or the same file (``/dev/stdout``): writing through the
    stream keeps its order with everything else printed, where reopening the path would not."""
    out = sys.stdout
    if not is_stdout(path):
        try:
            if not os.path.samestat(os.stat(path), os.fstat(out.fileno())):
                return None
        except (OSError, ValueError, AttributeError):  # no real descriptor (tests capture stdout)
            return None
    return out.buffer if binary and hasattr(out, "buffer") else out


def _named(exc: OSError, path: str | os.PathLike) -> OSError:
    """``exc`` with the path in it (a failed flush names no file), same class, same errno."""
    if exc.filename is not None or exc.errno is None:
        return exc
    return OSError(exc.errno, exc.strerror or str(exc), os.fspath(path))


@contextlib.contextmanager
def _write_through(path: str | os.PathLike, binary: bool, encoding: str | None, newline: str | None,
                   **kwargs: Any) -> Iterator[IO[Any]]:
    """Write into ``path`` as it is (appending: a FIFO or a device has no content to keep or lose).

    The block writes into memory and the whole is written at the end: a writer that seeks or checks its
    position (torch's zip writer) works, and a failure is one ``OSError`` from here, not the writer's
    confused follow-up error. Whole-file outputs (models, reports, plots) are small enough for that."""
    buffer: IO[Any] = io.BytesIO() if binary else io.StringIO(newline=newline)
    yield buffer
    data = buffer.getvalue()
    stream = _stdout_stream(path, binary)
    if stream is not None:
        stream.write(data)
        stream.flush()
        return
    text = {} if binary else {"encoding": encoding, "newline": newline}
    f = open(path, "ab" if binary else "a", **text, **kwargs)  # noqa: SIM115 - closed below
    done = False
    try:
        f.write(data)
        f.flush()
        done = True
    finally:
        try:
            f.close()
        except OSError:
            if done:
                raise  # else the first error (of the write above) is the one to report


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", *, encoding: str | None = "utf-8",
                 newline: str | None = None, fsync: bool = True, **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file to write ``path`` as a whole; it replaces ``path`` only if the block succeeds.

    ``mode`` is ``"w"`` / ``"wt"`` (text, default ``utf-8``) or ``"wb"``; ``"x"``
    modes refuse to replace an existing file (FileExistsError, checked at the
    start and again at the end). Missing parent folders are created. ``-``, devices and FIFOs are written
    through, symlinks followed (see the module notes); a failure raises ``OSError`` naming ``path``.
    """
    if mode not in _MODES:
        raise ValueError(f"atomic_write mode must be one of {sorted(_MODES)}, got {mode!r}")
    try:
        if writes_through(path):
            with _write_through(path, "b" in mode, encoding, newline, **kwargs) as f:
                yield f
        else:
            with _replace(replace_target(path), mode, encoding, newline, fsync, **kwargs) as f:
                yield f
    except OSError as exc:
        raise _named(exc, path) from None


@contextlib.contextmanager
def _replace(path: Path, mode: str, encoding: str | None, newline: str | None, fsync: bool,
             **kwargs: Any) -> Iterator[IO[Any]]:
    """The atomic replacement of a regular (or new) file: temporary file, fsync, ``os.replace``."""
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


def write_via_file(path: str | os.PathLike, save: Callable[[Path], Path], suffix: str = "") -> int:
    """Run ``save(file) -> file written``, a writer that replaces the file it is given (as the simulator's do),
    so that ``path`` gets the rules above: a write-through target gets the bytes copied in, a symlink's target
    is what ``save`` replaces. Returns the number of bytes written."""
    if not writes_through(path):
        return os.stat(save(replace_target(path))).st_size
    with tempfile.TemporaryDirectory(prefix="mavclass-out-") as tmp:
        data = Path(save(Path(tmp) / f"output{suffix}")).read_bytes()
    write_bytes_atomic(path, data, fsync=False)
    return len(data)
