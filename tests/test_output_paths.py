"""Command lines that cannot work are usage errors before any work (unwritable outputs, options that do not apply), never tracebacks after it."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli

ROOT = Path(__file__).resolve().parents[1]
LOG = str(ROOT / "logs" / "quadcopter.tlog")


@pytest.fixture
def blocked(tmp_path) -> Path:
    """A path whose folder is a regular file: nothing can be written under it (whoever runs the tests)."""
    (tmp_path / "a-file").write_text("x")
    return tmp_path / "a-file" / "sub"


@pytest.mark.parametrize("argv", [
    ["label", LOG, "--timeline", "{p}/t.csv"],
    ["label", LOG, "--plot", "{p}/f.png"],
    ["evaluate", "--family", "paper", "--per-class", "2", "--json", "{p}/e.json"],
    ["evaluate", "--family", "paper", "--per-class", "2", "--plots", "{p}/plots"],
    ["train", "--per-class", "2", "--budget", "1", "-o", "{p}/m.pt"],
    ["train", "--per-class", "2", "--budget", "1", "--plots", "{p}/plots"],
    ["listen", "--replay", LOG, "--json", "--out", "{p}/l.jsonl"],
    ["listen", "--replay", LOG, "--record", "{p}/r.tlog"],
    ["sim", "--duration", "1", "--speed", "0", "--record", "{p}/s.tlog"],
    ["dataset", "--family", "paper", "--per-class", "2", "--out", "{p}/d.npz"],
    ["dataset", "--family", "paper", "--per-class", "2", "--out", "{tmp}/d.npz", "--plot", "{p}/d.png"],
])
def test_unwritable_output_is_a_usage_error_before_any_work(argv, blocked, tmp_path):
    args = [a.format(p=blocked, tmp=tmp_path) for a in argv]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2, res.output
    assert "cannot write in" in res.output and "Traceback" not in res.output
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a-file"]  # nothing was made, not even the good output


def test_missing_output_folders_are_made_when_written_and_probes_leave_nothing(tmp_path):
    new = tmp_path / "new" / "deeper"
    res = CliRunner().invoke(cli, ["label", LOG, "--format", "csv", "--timeline", str(new / "t.csv"),
                                   "--plot", str(new / "p" / "f.png")])
    assert res.exit_code == 0, res.output
    assert (new / "t.csv").read_text().startswith("file,") and (new / "p" / "f.png").stat().st_size > 1000
    res = CliRunner().invoke(cli, ["listen", "--replay", LOG, "--speed", "50", "--json",
                                   "--out", str(tmp_path / "l" / "x.jsonl"), "--record", str(tmp_path / "r" / "x.tlog")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "l" / "x.jsonl").read_text().count("\n") >= 1 and (tmp_path / "r" / "x.tlog").stat().st_size > 0
    assert not list(tmp_path.rglob(".mavclass-probe*"))  # the probes are gone


def test_a_usage_error_makes_no_output_folder(tmp_path):
    res = CliRunner().invoke(cli, ["train", "--family", "paper", "--wind", "gusty", "-o", str(tmp_path / "new" / "m.pt")])
    assert res.exit_code == 2 and not list(tmp_path.iterdir())


def test_a_model_that_cannot_be_saved_after_training_is_kept_in_the_temp_folder(blocked, tmp_path, monkeypatch):
    import tempfile

    from mavclass.cli.train_cmd import _save_or_rescue
    from mavclass.model.modelfile import load_model

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    bundle = load_model(ROOT / "models" / "default.pt")
    with pytest.raises(click.ClickException) as err:
        _save_or_rescue(bundle, str(blocked / "m.pt"))
    rescued = list(tmp_path.glob("mavclass-rescued-*.pt"))
    assert len(rescued) == 1 and str(rescued[0]) in err.value.message
    assert load_model(rescued[0]).class_names == bundle.class_names


@pytest.mark.parametrize("argv, hint", [
    (["listen", "--speed", "5"], "--speed"),  # a live link has no speed; only a replay does
    (["evaluate", "--family", "paper", "--per-class", "2", "--rate", "33"], "--rate"),  # 100 Hz steps
    (["label", LOG, "--jobs", "-3"], "--jobs"),
])
def test_options_that_cannot_apply_are_usage_errors(argv, hint):
    res = CliRunner().invoke(cli, argv)
    assert res.exit_code == 2 and hint in res.output and "Traceback" not in res.output, res.output


def test_sim_to_a_plain_path_says_it_writes_a_file(tmp_path):
    raw = tmp_path / "udpout127.0.0.1"  # a mistyped link is a plain path: pymavlink writes a file there
    res = CliRunner().invoke(cli, ["sim", "--to", str(raw), "--duration", "1", "--speed", "0"])
    assert res.exit_code == 0, res.output
    assert f"to the file {raw}" in res.output
    assert raw.read_bytes()[:1] in (b"\xfd", b"\xfe")  # MAVLink 2 / 1 start bytes
