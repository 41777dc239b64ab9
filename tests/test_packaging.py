"""The package installs anywhere: the wheel carries the shipped model, and an installed copy labels a
log from another folder (issue 14)."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(ROOT)], capture_output=True, text=True, timeout=240)
    if proc.returncode != 0:
        pytest.fail(f"pip wheel failed: {proc.stderr[-2000:]}")
    wheels = list(out.glob("mavclass-*.whl"))
    assert len(wheels) == 1
    return wheels[0]


def test_the_wheel_carries_the_shipped_models(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "mavclass/models/default.pt" in names
    assert "mavclass/models/paper.pt" in names
    assert not any(n.startswith("tests/") for n in names)


def test_the_wheel_carries_the_licence(wheel):
    # issue 22 item 19: a LICENSE file, and the licence in the metadata
    z = zipfile.ZipFile(wheel)
    names = z.namelist()
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names)
    metadata = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "License: MIT" in metadata or "License-Expression: MIT" in metadata
    assert "MIT License" in (ROOT / "LICENSE").read_text()


@pytest.mark.slow
def test_an_installed_wheel_labels_a_log_from_another_folder(wheel, tmp_path):
    venv = tmp_path / "venv"
    # No --system-site-packages: from inside a venv that would expose the base interpreter's packages,
    # not this environment's (issue 22 item 1). The wheel's dependencies come from the running
    # environment through a .pth file of plain paths (its own .pth files, such as the source tree's
    # editable install, are not processed, so only the wheel provides mavclass).
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site_dir = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                              check=True, capture_output=True, text=True, timeout=60).stdout.strip()
    running = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(site_dir) / "running_environment.pth").write_text("".join(f"{p}\n" for p in running))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                    "--no-index", str(wheel)], check=True, timeout=240)
    where = tmp_path / "elsewhere"
    where.mkdir()
    code = ("import mavclass, sys; print(mavclass.__file__); "
            f"rows = mavclass.label_log({str(ROOT / 'logs' / 'quadcopter.tlog')!r}); "
            "print(rows[0].label, rows[0].reason)")
    proc = subprocess.run([str(py), "-c", code], cwd=where, capture_output=True, text=True, timeout=240,
                          env={"PATH": str(venv / "bin"), "HOME": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    first, result = proc.stdout.strip().splitlines()[:2]
    assert str(venv) in first  # the installed copy, not the source tree
    assert result.split()[0] in ("quadcopter", "rotorcraft"), result
