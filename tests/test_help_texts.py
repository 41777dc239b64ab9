"""Help texts a new user reads (issue 22 item 17): every demo option explained, no repository path
as the default model of an installed tool, train writes beside the user, not into a models/ folder."""

from __future__ import annotations

from click.testing import CliRunner

from mavclass.cli.main import cli


def _help(*command: str) -> str:
    res = CliRunner().invoke(cli, [*command, "--help"], terminal_width=200)
    assert res.exit_code == 0, res.output
    return res.output


def test_demo_seed_and_model_have_help():
    text = _help("demo")
    seed = next(line for line in text.splitlines() if line.strip().startswith("--seed"))
    model = next(line for line in text.splitlines() if line.strip().startswith("--model"))
    assert "Seed of the simulated missions" in seed and "shipped model" in model


def test_evaluate_names_no_repository_path_for_the_default_model():
    text = _help("evaluate")
    assert "models/default.pt" not in text and "shipped model" in text


def test_train_output_defaults_to_the_current_folder():
    text = _help("train")
    assert "models/model.pt" not in text and "[default: model.pt]" in text


def test_label_uses_the_cores_by_default():
    from mavclass.cli.label_cmd import label

    jobs = next(p for p in label.params if p.name == "jobs")
    assert jobs.default == 0 and "one per core" in jobs.help


def test_calibrate_prints_a_readable_summary_not_raw_json():
    from mavclass.model.classifier import Classifier

    text = Classifier.load(None).bundle.calibration.summary()
    assert "{" not in text and "window temperature" in text and "residual limits" in text
    assert len(text.splitlines()) <= 10


def test_bench_model_says_what_turn_about_meant():
    from mavclass.cli.main import cli

    text = CliRunner().invoke(cli, ["bench", "model", "--help"], terminal_width=200).output
    assert "turn about" not in text and "alternately" in text


def test_train_draws_no_progress_bar_into_a_pipe(monkeypatch, tmp_path):
    # issue 22 item 17: a piped train log was full of bar redraws
    from mavclass.training import pipeline

    seen = {}

    def fake_run(*args, progress, **kw):
        seen["progress"] = progress
        raise ValueError("stop here")  # the CLI reports it as one line

    monkeypatch.setattr(pipeline, "run_training", fake_run)
    from mavclass.cli.main import cli

    res = CliRunner().invoke(cli, ["train", "--per-class", "1", "--budget", "1", "-o", str(tmp_path / "m.pt")])
    assert "progress" in seen, res.output
    assert seen["progress"] is False  # CliRunner's stderr is not a terminal
