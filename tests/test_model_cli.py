"""train / evaluate commands through click's CliRunner: files written, JSON keys, clean user errors."""

import json

import torch
from click.testing import CliRunner

from mavclass.cli.main import cli

torch.set_num_threads(1)


def _recipe(tmp_path, data: str, training: str = "") -> str:
    path = tmp_path / "tiny.toml"
    path.write_text(f"[data]\n{data}\n[training]\n{training}\n")
    return str(path)


def test_train_then_evaluate(tmp_path):
    runner = CliRunner()
    model = tmp_path / "tiny.pt"
    recipe = _recipe(tmp_path, "families = ['paper']\nper_class = 6\nsim_rate = 20\nwindow = 3", "epochs = 2")
    res = runner.invoke(cli, ["train", "--recipe", recipe, "--seed", "5", "-o", str(model), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "seed 5" in res.output and model.is_file() and (tmp_path / "tiny.loss.png").is_file()
    out = tmp_path / "eval.json"
    res = runner.invoke(cli, ["evaluate", "--model", str(model), "--family", "paper", "--per-class", "4", "--seed", "9",
                              "--sim-rate", "20", "--noise", "paper", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "seed 9" in res.output and "paper-style accuracy" in res.output
    data = json.loads(out.read_text())
    for key in ("accuracy_informative", "ambiguous_share", "accuracy_paper_style", "report", "noise", "seed"):
        assert key in data, key
    assert data["seed"] == 9 and data["windows"] == 12 and len(data["noise"]) == 4
    assert set(data["report"]) >= {"quadcopter", "fixed-wing", "helicopter", "accuracy"}
    assert {"precision", "recall", "f1", "support"} <= set(data["report"]["quadcopter"])
    assert 0.0 <= data["accuracy_paper_style"] <= 1.0


def test_paper_recipe_runs_with_early_stopping_state(tmp_path):
    from mavclass.model.modelfile import load_model

    model = tmp_path / "paper.pt"
    recipe = _recipe(tmp_path, "per_class = 10\nsim_rate = 10\nwindow = 2", "base = 'paper'")
    res = CliRunner().invoke(cli, ["train", "--recipe", recipe, "--family", "paper", "--epochs", "2", "--seed", "1",
                                   "-o", str(model), "--no-progress"])
    assert res.exit_code == 0, res.output
    rec = load_model(model).training
    assert rec["recipe"]["name"] == "paper" and rec["recipe"]["batch_samples"] == 256 and rec["seed"] == 1
    assert len(rec["history"]["val_loss"]) == 2  # one validation pass per epoch


def test_user_errors_are_clean(tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["evaluate", "--model", str(tmp_path / "missing.pt")])
    assert res.exit_code != 0 and "missing.pt" in res.output and "Traceback" not in res.output
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    res = runner.invoke(cli, ["evaluate", "--model", str(bad)])
    assert res.exit_code != 0 and "bad.pt" in res.output and res.exception is None or isinstance(res.exception, SystemExit)
    res = runner.invoke(cli, ["train", "--recipe", _recipe(tmp_path, "loss = [0, 1.5]"), "-o", str(tmp_path / "x.pt")])
    assert res.exit_code == 2 and "--recipe" in res.output and "data.loss" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "x.pt").exists()
    res = runner.invoke(cli, ["train", "--rate", "20", "-o", str(tmp_path / "x.pt")])  # it meant two things
    assert res.exit_code == 2 and "grid_rate" in res.output and "sim_rate" in res.output


def test_train_from_labelled_logs(tmp_path):
    """Sample logs: labels from HEARTBEAT (.tlog) and firmware/frame messages (.bin), plus a manifest."""
    from pathlib import Path

    from mavclass.model.modelfile import load_model

    logs = Path(__file__).resolve().parents[1] / "logs"
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(f"file,label\n{logs / 'quadcopter.tlog'},quadcopter\n{logs / 'fixed-wing.tlog'},fixed-wing\n")
    runner = CliRunner()
    model = tmp_path / "logs.pt"
    recipe = _recipe(tmp_path, "window = 5\ngrid_rate = 10", "epochs = 2")
    res = runner.invoke(cli, ["train", "--logs", str(logs / "helicopter.bin"), "--logs", str(logs / "quadcopter.bin"),
                              "--manifest", str(manifest), "--recipe", recipe, "-o", str(model), "--no-progress"])
    assert res.exit_code == 0, res.output
    bundle = load_model(model)
    assert bundle.class_names == ["quadcopter", "fixed-wing", "helicopter"] and bundle.window_seconds == 5.0
    assert bundle.training["data"]["trajectories"] == 4  # one group per labelled vehicle


def test_evaluate_plots_write_every_sweep(tmp_path):
    """--plots: confusion matrix and accuracy against window, telemetry rate and loss, as PNG and in the JSON."""
    from mavclass.training.eval_run import LOSS_SWEEP, RATE_SWEEP, WINDOW_SWEEP

    out = tmp_path / "e.json"
    res = CliRunner().invoke(cli, ["evaluate", "--family", "missions", "--per-class", "1", "--seed", "5",
                                   "--plots", str(tmp_path / "p"), "--json", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("confusion", "accuracy_vs_window", "accuracy_vs_rate", "accuracy_vs_loss"):
        png = tmp_path / "p" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    report = json.loads(out.read_text())
    by_scenario = report["by_scenario"]  # mission phases, every window counted once
    assert sum(r["windows"] for r in by_scenario) == report["windows"]
    from sim.autopilot.mission_plan import PHASES

    assert {r["scenario"] for r in by_scenario} <= set(PHASES) | {"landed"}
    sweeps = report["sweeps"]
    assert [r["window_seconds"] for r in sweeps["window"]] == list(WINDOW_SWEEP)
    assert [r["telemetry_rate"] for r in sweeps["rate"]] == list(RATE_SWEEP)
    assert [r["packet_loss"] for r in sweeps["loss"]] == list(LOSS_SWEEP)
    for rows in sweeps.values():
        assert all(0.0 <= r["accuracy_informative"] <= 1.0 for r in rows)


def test_scenario_of_reads_fast_path_and_analytic_sources():
    from mavclass.training.evaluation import scenario_of

    assert scenario_of("sim:quadcopter:3:mission:patrol@cruise#4:1") == "cruise"
    assert scenario_of("sim:helicopter:0:yaw_left") == "yaw_left"
    assert scenario_of("sim:fixed-wing:1:pitch_down#2:1") == "pitch_down"
    assert scenario_of("logs/x.tlog:1:1") == "?"



def test_held_out_sizes_need_the_missions_family():
    res = CliRunner().invoke(cli, ["evaluate", "--family", "paper", "--held-out-sizes"])
    assert res.exit_code == 2 and "--held-out-sizes" in res.output and "Traceback" not in res.output
