"""Outputs never clobber: only regular (or new) files are replaced; '-', devices and FIFOs are written
through, symlinks are followed, and a failed write is one line and exit 1."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.outputs.atomic import (
    atomic_write,
    replace_target,
    write_text_atomic,
    write_via_file,
    writes_through,
)

ROOT = Path(__file__).resolve().parents[1]
LOG = str(ROOT / "logs" / "quadcopter.tlog")
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def is_char_device(path: str | Path) -> bool:
    return stat.S_ISCHR(os.lstat(path).st_mode)


def read_fifo(path: Path) -> tuple[threading.Thread, list[bytes]]:
    """A reader on the FIFO (opening it for writing blocks until one is there)."""
    got: list[bytes] = []

    def run() -> None:
        with open(path, "rb") as f:
            got.append(f.read())

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, got


def device_copy(folder: Path, of: str) -> Path:
    """A character device of our own with ``of``'s numbers, in a temp folder: a broken writer then replaces
    the copy, never the system's device (as root it could). Needs root; otherwise the system's device is
    used, which a non-root writer cannot replace anyway."""
    if not IS_ROOT:
        return Path(of)
    dev = folder / Path(of).name
    os.mknod(dev, 0o666 | stat.S_IFCHR, os.stat(of).st_rdev)
    return dev


@pytest.fixture
def char_device(tmp_path: Path) -> Path:
    """/dev/null's twin in the temp folder (skipped when we cannot make one)."""
    if not IS_ROOT:
        pytest.skip("making a character device needs root")
    return device_copy(tmp_path, "/dev/null")


@pytest.fixture
def full(tmp_path: Path) -> Path:
    """/dev/full, or as root its twin in the temp folder (every write fails with ENOSPC)."""
    (tmp_path / "dev").mkdir()
    return device_copy(tmp_path / "dev", "/dev/full")


@pytest.fixture
def null(tmp_path: Path) -> Path:
    (tmp_path / "devnull").mkdir()
    return device_copy(tmp_path / "devnull", "/dev/null")


# --- the writer -------------------------------------------------------------------------------


def test_regular_and_new_files_are_replaced_and_special_files_written_through(tmp_path: Path) -> None:
    (tmp_path / "old.csv").write_text("old")
    assert not writes_through(tmp_path / "old.csv") and not writes_through(tmp_path / "new.csv")
    assert writes_through("-") and writes_through("/dev/null") and writes_through("/dev/stdout")  # read-only checks
    os.mkfifo(tmp_path / "fifo")
    assert writes_through(tmp_path / "fifo")


def test_a_fifo_is_written_through_and_stays_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    reader, got = read_fifo(fifo)
    write_text_atomic(fifo, "a,b\n1,2\n")
    reader.join(10)
    assert got == [b"a,b\n1,2\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and sorted(os.listdir(tmp_path)) == ["fifo"]


def test_a_symlink_is_followed_and_stays_a_link(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "t.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_text_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new" and sorted(os.listdir(tmp_path / "real")) == ["t.csv"]
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "real" / "made.csv")
    write_text_atomic(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "real" / "made.csv").read_text() == "made"
    assert replace_target(link) == target.resolve()


def test_a_character_device_stays_a_device(char_device: Path) -> None:
    write_text_atomic(char_device, "into the void\n")
    with atomic_write(char_device, "wb") as f:
        f.write(b"bytes too")
    assert is_char_device(char_device) and sorted(os.listdir(char_device.parent)) == [char_device.name]


def test_dev_full_raises_naming_it_and_stays_a_device(full: Path) -> None:
    with pytest.raises(OSError) as err:
        write_text_atomic(full, "x" * 100)
    assert err.value.filename == str(full) and "No space" in str(err.value)
    assert is_char_device(full)


def test_dev_stdout_and_dash_go_to_our_stdout_in_order() -> None:
    code = ("from mavclass.outputs.atomic import write_text_atomic as w\n"
            "print('first', flush=True); w('-', 'dash\\n'); w('/dev/stdout', 'dev\\n'); print('last')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out == "first\ndash\ndev\nlast\n"
    assert os.path.islink("/dev/stdout") or is_char_device("/dev/stdout")


def test_a_simulator_writer_gets_the_same_rules(tmp_path: Path, full: Path) -> None:
    def save(path: Path) -> Path:  # replaces what it is given, as sim's writers do
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(b"PK data")
        os.replace(tmp, path)
        return path

    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    reader, got = read_fifo(fifo)
    assert write_via_file(fifo, save, ".npz") == 7
    reader.join(10)
    assert got == [b"PK data"] and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    (tmp_path / "target.npz").write_bytes(b"old")
    (tmp_path / "link.npz").symlink_to(tmp_path / "target.npz")
    write_via_file(tmp_path / "link.npz", save, ".npz")
    assert (tmp_path / "link.npz").is_symlink() and (tmp_path / "target.npz").read_bytes() == b"PK data"
    with pytest.raises(OSError):
        write_via_file(full, save, ".npz")
    assert is_char_device(full)


# --- the commands ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def labelled(tmp_path_factory) -> tuple[Path, str]:
    """One label run writing every output to a regular file, to compare the others with."""
    folder = tmp_path_factory.mktemp("label")
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(folder / "t.csv")])
    assert res.exit_code == 0, res.output
    return folder / "t.csv", res.output


def test_label_says_what_it_wrote_and_rounds_csv(labelled: tuple[Path, str]) -> None:
    timeline, output = labelled
    n = len(timeline.read_text().splitlines())
    assert f"wrote {n} lines to {timeline}" in output
    import csv

    for path_rows in (list(csv.DictReader(timeline.open())),):
        for row in path_rows:
            for key in ("confidence", "t_start", "p_quadcopter"):
                mantissa = row[key].split("e")[0].lstrip("-").replace(".", "").lstrip("0")
                assert len(mantissa) <= 4 or float(row[key]) >= 1e4, (key, row[key])


def test_label_timeline_dash_goes_to_stdout_alone() -> None:
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "json", "--timeline", "-"])
    assert res.exit_code == 0, res.output
    assert "file,system_id,component_id,window,t_start" in res.stdout
    assert "wrote" not in res.stdout and "lines to stdout" in res.stderr


def test_label_timeline_to_dev_full_is_one_line_and_exit_1(full: Path) -> None:
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(full)])
    assert res.exit_code == 1
    assert res.stderr.strip().splitlines() == [f"Error: cannot write {full}: No space left on device"]
    assert is_char_device(full)


def test_label_timeline_to_a_fifo_a_symlink_and_a_device(tmp_path: Path, labelled: tuple[Path, str],
                                                         null: Path) -> None:
    expected = labelled[0].read_bytes()
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    reader, got = read_fifo(fifo)
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(fifo)])
    reader.join(30)
    assert res.exit_code == 0, res.output
    assert got == [expected] and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    target = tmp_path / "target.csv"
    target.write_text("old")
    (tmp_path / "link.csv").symlink_to(target)
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(tmp_path / "link.csv")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "link.csv").is_symlink() and target.read_bytes() == expected
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(null)])
    assert res.exit_code == 0 and is_char_device(null)


def test_label_to_our_own_character_device(char_device: Path) -> None:
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(char_device),
                                   "--plot", str(char_device)])
    assert res.exit_code == 0, res.output
    assert is_char_device(char_device) and sorted(os.listdir(char_device.parent)) == [char_device.name]


# every output option: a full device is one line and exit 1, the device stays; a regular file is named

FAST_WRITERS = [  # (argv with {o} for the output, the option tested)
    (["dataset", "--family", "paper", "--per-class", "1", "--seconds", "2", "--quiet", "--out", "{o}"], "--out"),
    (["sim", "--duration", "1", "--speed", "0", "--to", "udpout:127.0.0.1:9", "--record", "{o}"], "--record"),
    (["listen", "--replay", LOG, "--speed", "100", "--json", "--out", "{o}"], "--out"),
    (["listen", "--replay", LOG, "--speed", "100", "--json", "--record", "{o}"], "--record"),
]


def error_lines(res) -> list[str]:
    assert "Traceback" not in res.output, res.output
    return [line for line in res.stderr.splitlines() if line.startswith("Error")]


@pytest.mark.parametrize("argv, option", FAST_WRITERS, ids=[f"{a[0]} {o}" for a, o in FAST_WRITERS])
def test_a_full_device_is_one_error_line_and_exit_1(argv, option, full: Path) -> None:
    res = CliRunner().invoke(cli, [a.format(o=full) for a in argv])
    assert res.exit_code == 1, res.output
    assert len(error_lines(res)) == 1 and str(full) in error_lines(res)[0], res.stderr
    assert is_char_device(full) and os.listdir(full.parent) == [full.name]


@pytest.mark.parametrize("argv, option", FAST_WRITERS, ids=[f"{a[0]} {o}" for a, o in FAST_WRITERS])
def test_every_command_names_the_file_it_wrote_on_stderr(argv, option, tmp_path: Path) -> None:
    out = tmp_path / ("o.npz" if argv[0] == "dataset" else "o.jsonl" if option == "--out" else "o.tlog")
    res = CliRunner().invoke(cli, [a.format(o=out) for a in argv])
    assert res.exit_code == 0, res.output
    assert f"wrote {out}" in res.stderr and "wrote" not in res.stdout
    assert out.stat().st_size > 0


@pytest.mark.parametrize("argv", [
    ["sim", "--record", "-"], ["listen", "--out", "-"], ["train", "-o", "-"], ["dataset", "--out", "-"],
    ["evaluate", "--json", "-"],
])
def test_dash_is_refused_where_stdout_carries_other_output(argv) -> None:
    res = CliRunner().invoke(cli, argv)
    assert res.exit_code == 2 and "stdout" in res.output and "Traceback" not in res.output, res.output


def test_devices_and_fifos_need_no_probe_file_beside_them(tmp_path: Path) -> None:
    """A device's folder (/dev) may not take a file: the option check must not ask it to."""
    import click

    from mavclass.cli.options import OutputPath

    os.mkfifo(tmp_path / "fifo")
    os.chmod(tmp_path, 0o500)  # no new files here (root ignores this, hence the check below)
    try:
        for value in ("/dev/null", str(tmp_path / "fifo"), "-"):
            assert OutputPath().convert(value, None, None) == value
    finally:
        os.chmod(tmp_path, 0o700)
    assert sorted(os.listdir(tmp_path)) == ["fifo"]
    with pytest.raises(click.BadParameter):
        OutputPath(dash=False).convert("-", None, None)


def test_train_model_to_a_full_device_is_one_line_and_kept(full: Path, tmp_path: Path, monkeypatch) -> None:
    import tempfile

    import click

    from mavclass.cli.train_cmd import _loss_plot, _save_or_rescue
    from mavclass.model.modelfile import load_model

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    bundle = load_model(ROOT / "models" / "default.pt")
    with pytest.raises(click.ClickException) as err:
        _save_or_rescue(bundle, str(full))
    assert "\n" not in err.value.message and "No space left" in err.value.message
    assert is_char_device(full) and list(tmp_path.glob("mavclass-rescued-*.pt"))
    assert _loss_plot({}, full, None, lambda h, p: pytest.fail("no plot in a device's folder")) is None


def test_evaluate_plots_to_a_full_device_are_one_line(full: Path, tmp_path: Path, capsys) -> None:
    import click

    from mavclass.cli.evaluate_cmd import _drawn

    def draw(data, path: Path, title: str) -> None:  # as the plot_* functions: data, path, then labels
        write_text_atomic(path, f"{data} {title}")

    _drawn(draw, "table", tmp_path / "ok.png", "title")
    assert (tmp_path / "ok.png").read_text() == "table title"
    assert capsys.readouterr().err == f"wrote {tmp_path / 'ok.png'}\n"
    with pytest.raises(click.ClickException) as err:
        _drawn(draw, "table", full, "title")
    assert err.value.message == f"cannot write {full}: No space left on device" and is_char_device(full)
