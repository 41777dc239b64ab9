"""atomic_write: the destination holds the old content or the new one, never half of it."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mavclass.outputs.atomic import atomic_write, write_bytes_atomic, write_text_atomic


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_replaces_on_success(tmp_path: Path) -> None:
    p = tmp_path / "report.csv"
    p.write_text("old\n")
    with atomic_write(p) as f:
        f.write("a,b\n1,2\n")
        assert p.read_text() == "old\n"  # not visible until the block ends
    assert p.read_text() == "a,b\n1,2\n" and leftovers(tmp_path) == []


def test_error_keeps_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "model.pt"
    p.write_bytes(b"good model")
    with pytest.raises(RuntimeError), atomic_write(p, "wb") as f:
        f.write(b"half a mod")
        raise RuntimeError("interrupted")
    assert p.read_bytes() == b"good model" and leftovers(tmp_path) == []
    with pytest.raises(KeyboardInterrupt), atomic_write(tmp_path / "new.json") as f:
        f.write("{")
        raise KeyboardInterrupt
    assert not (tmp_path / "new.json").exists() and leftovers(tmp_path) == []


def test_killed_writer_leaves_the_old_file(tmp_path: Path) -> None:
    """SIGKILL in the middle of a large write: the destination is still the old, complete file."""
    p = tmp_path / "data.npz"
    p.write_bytes(b"complete old file")
    code = textwrap.dedent(f"""
        import sys, time
        from mavclass.outputs.atomic import atomic_write
        with atomic_write({str(p)!r}, "wb") as f:
            f.write(b"x" * 1_000_000)
            f.flush()
            print("writing", flush=True)
            time.sleep(30)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    assert p.read_bytes() == b"complete old file"
    assert all(name.startswith(".data.npz.") for name in leftovers(tmp_path))  # hidden, beside it


def test_modes_permissions_and_helpers(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "dir" / "x.txt"
    write_text_atomic(p, "héllo\n")
    assert p.read_text(encoding="utf-8") == "héllo\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask  # not the 0600 of a temporary file
    os.chmod(p, 0o640)
    write_bytes_atomic(p, b"bin")
    assert p.read_bytes() == b"bin" and stat.S_IMODE(p.stat().st_mode) == 0o640  # kept
    with pytest.raises(FileExistsError), atomic_write(p, "x") as f:
        f.write("never")
    assert p.read_bytes() == b"bin"
    with atomic_write(tmp_path / "fresh.txt", "x") as f:
        f.write("ok")
    assert (tmp_path / "fresh.txt").read_text() == "ok"
    with pytest.raises(ValueError):
        with atomic_write(p, "a"):
            pass
    with atomic_write(tmp_path / "arr.npz", "wb") as f:  # numpy writes into the open file
        np.savez(f, a=np.arange(3))
    assert np.load(tmp_path / "arr.npz")["a"].tolist() == [0, 1, 2]
    assert leftovers(tmp_path) == []
