"""``mavclass label``: aggregation over windows (unit, with small fakes) and the real logs in logs/."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mavclass.labelling import fleet as labelling
from mavclass.labelling.fleet import find_logs, label_file, summarise_track
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.verdicts.evidence import AMBIGUOUS
from mavclass.verdicts.verdict import ROTORCRAFT

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
REPO = Path(__file__).resolve().parents[1]
LOGS = REPO / "logs"


# --- fakes ------------------------------------------------------------------------------------


@dataclass
class FakeClassification:
    probabilities: np.ndarray
    labels: list[str]
    informative: np.ndarray
    losses: np.ndarray = None
    reasons: list[str] = field(default_factory=list)


def fake_windows(n: int, s: int = 10) -> WindowBatch:
    states = np.zeros((n, s, 12))
    states[..., 0] = np.arange(s)  # moving north
    return WindowBatch(states, np.zeros((n, s, 12)), rate=10.0, t_start=np.arange(n) * 1.0, motion=np.full(n, 5.0))


def fake_cls(labels: list[str], probs: list[list[float]], informative: list[bool]) -> FakeClassification:
    """Losses consistent with the probabilities: softmax(-gamma * loss) == p for the default gamma."""
    p = np.array(probs, dtype=float)
    return FakeClassification(p, labels, np.array(informative), losses=-np.log(p) / labelling.DEFAULT_GAMMA)


class FakeClassifier:
    """Labels a window by the sign of its mean north position (what the fake read_log encodes)."""

    class_names = CLASSES
    window_seconds = 1.0
    rate = 10.0
    gamma = 10.0
    calibration = None  # identity calibration

    def classify(self, windows: WindowBatch) -> FakeClassification:
        idx = np.clip(np.round(windows.states[:, :, 0].mean(axis=1)).astype(int), 0, 2)
        probs = np.full((len(windows), 3), 0.025)
        probs[np.arange(len(windows)), idx] = 0.95
        return fake_cls([CLASSES[i] for i in idx], probs.tolist(), [True] * len(windows))


def fake_read_log(path: Path) -> dict:
    """A 'log' is a text file: one line per vehicle, 'sysid class_index windows declared'."""
    out = {}
    for line in Path(path).read_text().splitlines():
        sysid, cls_index, n, declared = line.split()
        out[(int(sysid), 1)] = (int(cls_index), int(n), None if declared == "-" else declared)
    if not out:
        raise ValueError("empty log")
    return out


def fake_build_windows(track, seconds, rate, hop=None) -> WindowBatch:
    cls_index, n, _ = track
    states = np.zeros((n, 10, 12))
    states[..., 0] = float(cls_index)  # the class in the north position only (an attitude of 1 rad is no wing's)
    return WindowBatch(states, np.zeros((n, 10, 12)), rate, np.arange(n) * seconds, np.full(n, 5.0))


class _Declared(tuple):
    @property
    def declared(self):
        return self[2]


def _reader(path):
    return {k: _Declared(v) for k, v in fake_read_log(path).items()}


@pytest.fixture
def fake_model(monkeypatch):
    """Registers the fake classifier under a model name in the per-process cache."""
    monkeypatch.setitem(labelling._CLASSIFIERS, "fake-model", FakeClassifier())
    return "fake-model"


# --- aggregation (unit) -------------------------------------------------------------------------


def test_one_rule_over_evidence_windows_and_a_share_for_every_verdict():
    """The vehicle's verdict is the loss evidence of its class / rotorcraft windows; every window
    verdict (class, rotorcraft, ambiguous...) gets its share."""
    labels = ["quadcopter", "quadcopter", "helicopter", AMBIGUOUS, "helicopter", "helicopter"]
    probs = [[0.92, 0.04, 0.04], [0.8, 0.1, 0.1], [0.2, 0.1, 0.7], [1 / 3] * 3, [0.1, 0.1, 0.8], [0.1, 0.1, 0.8]]
    informative = [True, True, True, False, True, False]  # last helicopter window not informative
    row, timeline, _ = summarise_track("a.tlog", (3, 1), "quadcopter", fake_windows(6),
                                       fake_cls(labels, probs, informative), CLASSES)
    # window verdicts: a confident quadcopter, three unresolved rotorcraft, two static (ambiguous)
    assert [t["label"] for t in timeline] == ["quadcopter", ROTORCRAFT, ROTORCRAFT, AMBIGUOUS, ROTORCRAFT, AMBIGUOUS]
    assert timeline[0]["confidence"] == pytest.approx(0.92)
    assert timeline[1]["confidence"] == pytest.approx(0.9)  # rotorcraft: both rotorcraft classes together
    assert row["windows"] == 6 and row["informative"] == 4 and row["evidence"] == 4
    assert row["share_quadcopter"] == pytest.approx(1 / 6)
    assert row["share_rotorcraft"] == pytest.approx(3 / 6)
    assert row["share_helicopter"] == 0.0  # the classifier's own labels are not the verdicts
    assert row["share_ambiguous"] == pytest.approx(2 / 6)
    assert sum(row[f"share_{v}"] for v in labelling.share_names(CLASSES)) == pytest.approx(1.0)
    # the vehicle: softmax(-gamma * n * mean loss) over the 4 evidence windows (1-s windows at 0, 1, 2, 4 s: n = 4)
    geo = np.exp(4 * np.log(np.array([probs[i] for i in (0, 1, 2, 4)])).mean(0))
    p = geo / geo.sum()
    assert [row[f"p_{c}"] for c in CLASSES] == pytest.approx(list(p))
    # quadcopter is the better rotorcraft, but below 0.9: the verdict is rotorcraft, its confidence both together
    assert p[2] < p[0] < 0.9
    assert row["label"] == ROTORCRAFT and row["confidence"] == pytest.approx(p[0] + p[2])
    assert row["mismatch"] is False  # declared quadcopter: rotorcraft does not contradict it
    assert len(timeline) == 6 and timeline[3]["label"] == AMBIGUOUS and timeline[0]["p_quadcopter"] == pytest.approx(0.92)


def test_loss_vote_weighs_windows_by_how_well_they_separate_the_classes():
    """Three near-tied quadcopter windows lose to one clear helicopter window; window by window
    the three are only rotorcraft (no majority of window labels decides)."""
    probs = [[0.55, 0.01, 0.44]] * 3 + [[0.05, 0.01, 0.94], [1 / 3] * 3]
    labels = ["quadcopter"] * 3 + ["helicopter", AMBIGUOUS]
    cls = fake_cls(labels, probs, [True, True, True, True, False])  # the static window takes no part
    row, timeline, _ = summarise_track("a.tlog", (1, 1), "quadcopter", fake_windows(5), cls, CLASSES)
    # softmax(-gamma * n * mean loss): the four informative 1-s windows tile 4 s, so n = 4
    geo4 = np.exp(4 * np.log(np.array(probs[:4])).mean(0))
    assert geo4[2] / geo4.sum() >= 0.9
    assert row["label"] == "helicopter" and row["confidence"] == pytest.approx(geo4[2] / geo4.sum())
    assert row["mismatch"] is True  # declared quadcopter, confident helicopter
    assert [t["label"] for t in timeline] == [ROTORCRAFT] * 3 + ["helicopter", AMBIGUOUS]
    with pytest.raises(TypeError, match="vote"):  # one rule: --vote majority is gone
        summarise_track("a.tlog", (1, 1), None, fake_windows(5), cls, CLASSES, vote="majority")


def test_mismatch_needs_a_known_declared_class_and_confidence():
    probs = [[0.02, 0.96, 0.02]] * 3
    cls = fake_cls(["fixed-wing"] * 3, probs, [True] * 3)
    assert summarise_track("f", (1, 1), "quadcopter", fake_windows(3), cls, CLASSES)[0]["mismatch"] is True
    assert summarise_track("f", (1, 1), "fixed-wing", fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    assert summarise_track("f", (1, 1), "generic", fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    assert summarise_track("f", (1, 1), None, fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    unsure = fake_cls(["fixed-wing"] * 3, [[0.3, 0.6, 0.1]] * 3, [True] * 3)
    row = summarise_track("f", (1, 1), "quadcopter", fake_windows(3), unsure, CLASSES)[0]
    assert row["label"] == "fixed-wing" and row["confidence"] < 0.9 and row["mismatch"] is False
    # a rotorcraft declaring fixed-wing: unsure which rotorcraft, certain it is no fixed-wing
    split = fake_cls(["quadcopter"] * 3, [[0.55, 0.01, 0.44]] * 3, [True] * 3)
    row = summarise_track("f", (1, 1), "fixed-wing", fake_windows(3), split, CLASSES)[0]
    assert row["label"] == ROTORCRAFT and row["confidence"] >= 0.9 and row["mismatch"] is True
    assert row["p_quadcopter"] < 0.9
    for declared in ("quadcopter", "helicopter"):  # rotorcraft contradicts neither rotorcraft class
        assert summarise_track("f", (1, 1), declared, fake_windows(3), split, CLASSES)[0]["mismatch"] is False


def test_only_static_windows_give_ambiguous_and_no_confidence():
    cls = fake_cls([AMBIGUOUS] * 2, [[1 / 3] * 3] * 2, [False, False])
    row, _, _ = summarise_track("f", (1, 1), "quadcopter", fake_windows(2), cls, CLASSES)
    assert row["label"] == AMBIGUOUS and math.isnan(row["confidence"]) and row["mismatch"] is False


def test_find_logs_expands_folders_and_keeps_missing(tmp_path):
    (tmp_path / "sub").mkdir()
    for name in ["b.tlog", "a.BIN", "sub/c.tlog", "notes.txt"]:
        (tmp_path / name).write_bytes(b"x")
    found = find_logs([tmp_path, tmp_path / "missing.tlog", tmp_path / "b.tlog"])
    names = [p.name for p in found]
    assert names == ["a.BIN", "b.tlog", "c.tlog", "missing.tlog"]


def test_files_are_labelled_and_a_bad_one_gets_its_error_row(tmp_path, fake_model):
    good = tmp_path / "good.tlog"
    good.write_text("1 0 4 quadcopter\n2 1 3 quadcopter\n")
    empty = tmp_path / "empty.tlog"
    empty.write_text("")
    res = label_file(good, model=fake_model, read_log=_reader, build_windows=fake_build_windows)
    assert [(r["system_id"], r["label"], r["mismatch"]) for r in res.rows] == [(1, "quadcopter", False), (2, "fixed-wing", True)]
    bad = label_file(empty, model=fake_model, read_log=_reader, build_windows=fake_build_windows)
    assert bad.rows[0]["error"].startswith("unreadable: ValueError: empty log")


# --- real sample logs -------------------------------------------------------------------------

# truth of the shipped sample logs (logs/README.md): class by file name, and the multi-vehicle spoof log
SPOOF_LOG = "three-vehicles-spoof.tlog"
SPOOF_TRUTH = {1: ("quadcopter", False), 2: ("fixed-wing", True), 3: ("helicopter", False)}


def _truth(file: str, sysid: int) -> tuple[str, bool]:
    name = Path(file).name
    if name == SPOOF_LOG:
        return SPOOF_TRUTH[sysid]
    return next(c for c in CLASSES if name.startswith(c)), False


def _run(args: list[str]):
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    return CliRunner(mix_stderr=False).invoke(cli, ["label", *args]) if _has_mix_stderr() else \
        CliRunner().invoke(cli, ["label", *args])


def _has_mix_stderr() -> bool:
    import inspect

    from click.testing import CliRunner

    return "mix_stderr" in inspect.signature(CliRunner.__init__).parameters


needs_logs = pytest.mark.skipif(not any(LOGS.glob("*.tlog")), reason="sample logs not generated")


@pytest.fixture(scope="module")
def json_rows():
    res = _run([str(LOGS), "--format", "json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def _wrong_rows(json_rows, kinds: set[str]) -> list[str]:
    """Rows of vehicles of these true kinds whose label or mismatch flag is wrong."""
    wrong = []
    for r in json_rows:
        kind, spoofed = _truth(r["file"], r["system_id"])
        if kind in kinds and (r["label"] != kind or r["mismatch"] is not spoofed):
            wrong.append(f"{Path(r['file']).name} sys {r['system_id']}: truth {kind}{' (spoofed)' if spoofed else ''}, "
                         f"got {r['label']} conf {r['confidence']} mismatch {r['mismatch']} shares {r['shares']}")
    return wrong


@needs_logs
def test_label_json_gives_the_right_class_for_every_sample_log_and_flags_the_spoofer(json_rows):
    files = {Path(r["file"]).name for r in json_rows}
    assert {p.name for p in LOGS.iterdir() if p.suffix in (".tlog", ".bin")} <= files
    for r in json_rows:
        for key in ("file", "system_id", "label", "confidence", "windows", "declared", "mismatch", "error"):
            assert key in r
        assert r["error"] is None and r["windows"] >= 1
        kind, spoofed = _truth(r["file"], r["system_id"])
        if not spoofed:
            assert r["declared"] == kind, r
    # fixed-wing against rotorcraft, and the spoofer (a fixed-wing declaring another type)
    wrong = _wrong_rows(json_rows, {"fixed-wing"})
    wrong += [w for w in _wrong_rows(json_rows, {"quadcopter", "helicopter"})
              if "got fixed-wing" in w or "(spoofed)" in w]
    assert not wrong, "\n".join(wrong)


def _wrong_rotorcraft_rows(rows) -> list[str]:
    """Rotorcraft vehicles whose verdict is neither their class nor ``rotorcraft``."""
    wrong = []
    for r in rows:
        kind, spoofed = _truth(r["file"], r["system_id"])
        if kind in ("quadcopter", "helicopter") and (r["label"] not in (kind, ROTORCRAFT) or r["mismatch"] is not spoofed):
            wrong.append(f"{Path(r['file']).name} sys {r['system_id']}: truth {kind}, got {r['label']} "
                         f"conf {r['confidence']} mismatch {r['mismatch']} shares {r['shares']}")
    return wrong


@needs_logs
def test_label_tells_quadcopter_from_helicopter_on_every_sample_log_that_manoeuvres(json_rows):
    """Where a log has windows with a horizontal manoeuvre (what separates the two), a rotorcraft gets its
    own class or the unresolved ``rotorcraft``, never the other rotorcraft class (that would need >= 0.9)."""
    manoeuvring = [r for r in json_rows if r["manoeuvring"] >= 1]
    wrong = _wrong_rotorcraft_rows(manoeuvring)
    assert not wrong, "\n".join(wrong)
    assert sum(_truth(r["file"], r["system_id"])[0] != "fixed-wing" for r in manoeuvring) >= 6


@needs_logs
def test_label_gives_every_rotorcraft_sample_log_its_class_or_rotorcraft(json_rows):
    """Never the wrong rotorcraft class; the hover mission (no horizontal manoeuvre, issue 4), where
    quadcopter and helicopter differ only through the unknown wind, comes out rotorcraft or helicopter."""
    wrong = _wrong_rotorcraft_rows(json_rows)
    assert not wrong, "\n".join(wrong)
    hover = [r for r in json_rows if Path(r["file"]).name == "helicopter.tlog"]
    assert len(hover) == 1 and hover[0]["label"] in (ROTORCRAFT, "helicopter"), hover


@needs_logs
def test_label_table_and_csv_agree_with_json(json_rows):
    res = _run([str(LOGS), "--format", "csv"])
    assert res.exit_code == 0
    df = pd.read_csv(StringIO(res.stdout))
    assert list(zip(df["file"], df["system_id"], df["label"], strict=True)) == \
        [(r["file"], r["system_id"], r["label"]) for r in json_rows]
    res = _run([str(LOGS)])
    assert res.exit_code == 0
    table = res.stdout.splitlines()
    assert table[0].split()[:5] == ["file", "sys", "declared", "label", "conf"]
    data_width = table[0].index("flag") + len("flag")  # then only free text: why
    assert data_width <= 120, "the table's data columns fit a 120-column terminal"
    for line, r in zip(table[1:], json_rows, strict=True):
        cells = line.split()
        assert cells[0] == Path(r["file"]).name and int(cells[1]) == r["system_id"] and cells[3] == r["label"]


@needs_logs
def test_a_rotorcraft_class_verdict_is_always_confident_and_no_row_is_a_guess(json_rows):
    """The old 'a guess' note is replaced by the rotorcraft verdict: quadcopter or helicopter only at
    >= 0.9; below that, rotorcraft."""
    for r in json_rows:
        assert "guess" not in (r["note"] or "") and "guess" not in (r["reason"] or ""), r
        if r["label"] in ("quadcopter", "helicopter"):
            assert r["confidence"] >= 0.9, r
        if r["label"] == ROTORCRAFT:
            assert max(r["p_quadcopter"], r["p_helicopter"]) < 0.9, r
            assert r["confidence"] == pytest.approx(r["p_quadcopter"] + r["p_helicopter"]), r
    assert any(r["label"] == ROTORCRAFT for r in json_rows), "the sample logs include unresolved rotorcraft"


@needs_logs
def test_damaged_and_unreadable_files_get_error_rows_and_exit_1(tmp_path):
    good = LOGS / "quadcopter.tlog"
    data = good.read_bytes()
    (tmp_path / "truncated.tlog").write_bytes(data[:40])
    (tmp_path / "empty.tlog").write_bytes(b"")
    (tmp_path / "picture.tlog").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    (tmp_path / "random.bin").write_bytes(np.random.default_rng(0).bytes(5000))
    res = _run([str(good), str(tmp_path), str(tmp_path / "missing.tlog"), "--format", "json"])
    assert res.exit_code == 1
    assert "Traceback" not in res.output and "Traceback" not in (res.stderr if _has_mix_stderr() else "")
    rows = {Path(r["file"]).name: r for r in json.loads(res.stdout)}
    assert rows["quadcopter.tlog"]["error"] is None and rows["quadcopter.tlog"]["label"] in (*CLASSES, ROTORCRAFT)
    for name in ("empty.tlog", "picture.tlog", "random.bin", "missing.tlog"):
        assert rows[name]["error"], rows[name]
    assert "empty" in rows["empty.tlog"]["error"] and "no such file" in rows["missing.tlog"]["error"]
    # a log cut after a few records is readable but too short: a row with a note, not a crash
    assert "truncated.tlog" in rows
    for fmt in ("table", "csv"):
        res = _run([str(good), str(tmp_path), str(tmp_path / "missing.tlog"), "--format", fmt])
        assert res.exit_code == 1 and res.exception is None or isinstance(res.exception, SystemExit), res.output
        assert "no such file" in res.stdout and "quadcopter.tlog" in res.stdout


def test_a_bad_model_file_is_one_clear_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    res = _run([str(LOGS), "--model", str(bad)])
    assert res.exit_code == 1 and str(bad) in res.output and "Traceback" not in res.output


@needs_logs
def test_jobs_and_dask_give_the_same_table_as_one_process(json_rows, tmp_path):
    from dask.distributed import LocalCluster

    local = _run([str(LOGS), "--format", "csv", "--timeline", str(tmp_path / "t1.csv")])
    pooled = _run([str(LOGS), "--format", "csv", "--jobs", "2"])
    assert local.exit_code == 0 and pooled.exit_code == 0
    _same_table(pooled.stdout, local.stdout)
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None) as cluster:
        dasked = _run([str(LOGS), "--format", "csv", "--dask", cluster.scheduler_address,
                       "--timeline", str(tmp_path / "t2.csv")])
    assert dasked.exit_code == 0, dasked.output
    _same_table(dasked.stdout, local.stdout)
    _same_table((tmp_path / "t2.csv").read_text(), (tmp_path / "t1.csv").read_text())


def _same_table(got: str, want: str) -> None:
    """Same rows, same text cells, floats equal up to torch thread-count rounding (1e-9)."""
    a, b = pd.read_csv(StringIO(got)), pd.read_csv(StringIO(want))
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-9, atol=1e-12)


@needs_logs
def test_timeline_and_plot(tmp_path):
    tl, png = tmp_path / "timeline.csv", tmp_path / "plot.png"
    res = _run([str(LOGS / SPOOF_LOG), "--timeline", str(tl), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(tl)
    assert set(df["system_id"]) == {1, 2, 3}
    assert {"t_start", "t_end", "label", "informative", *[f"p_{c}" for c in CLASSES]} <= set(df.columns)
    # CSV numbers carry 4 significant digits: each p is within 5e-5 of its value
    assert np.allclose(df[[f"p_{c}" for c in CLASSES]].sum(axis=1), 1.0, rtol=0, atol=2e-4)
    # each vehicle's "manoeuvring" count is its informative windows with a horizontal manoeuvre
    from mavclass.telemetry.motion import MANOEUVRE_SPREAD

    rows = json.loads(_run([str(LOGS / SPOOF_LOG), "--format", "json"]).output)
    for row in rows:
        mine = df[df["system_id"] == row["system_id"]]
        assert row["manoeuvring"] == int((mine["informative"] & (mine["horizontal_spread"] >= MANOEUVRE_SPREAD)).sum())
    assert df["horizontal_spread"].max() >= MANOEUVRE_SPREAD > df["horizontal_spread"].min() >= 0.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
