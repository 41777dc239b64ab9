"""Datasets: deterministic generation, .npz round trip without pickles, the CLI and its plot."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from sim.airframes import CLASS_NAMES
from sim.dataset import DatasetError, generate_dataset, load_dataset, save_dataset
from sim.scenarios import generate_batch
from sim.scenarios.paper import FW_CONDITIONS, HELI_CONDITIONS, QUAD_CONDITIONS, paper_batch

CONDITIONS = {"quadcopter": QUAD_CONDITIONS, "fixed-wing": FW_CONDITIONS, "helicopter": HELI_CONDITIONS}


@pytest.fixture(scope="module")
def small() -> object:
    return generate_dataset("paper", 5, 2.0, 50.0, seed=42, progress=False)


def test_generated_shapes_labels_and_metadata(small) -> None:
    ds = small
    assert ds.states.shape == (15, 100, 12) and ds.derivatives.shape == (15, 100, 12)
    assert ds.states.dtype == np.float64
    np.testing.assert_allclose(ds.time, np.arange(100) / 50.0)
    assert ds.class_names == CLASS_NAMES
    np.testing.assert_array_equal(ds.labels, np.repeat([0, 1, 2], 5))
    assert ds.counts() == {"quadcopter": 5, "fixed-wing": 5, "helicopter": 5}
    for lab, scen in zip(ds.labels, ds.scenarios, strict=True):
        assert scen in CONDITIONS[ds.class_names[lab]]
    assert ds.params["quadcopter"]["kT"] == 3e-5 and ds.params["fixed-wing"]["CL_alpha"] == 5.7
    assert ds.params["helicopter"]["d"] == 0.9
    assert (ds.seed, ds.family, ds.rate, ds.seconds) == (42, "paper", 50.0, 2.0)


def test_same_seed_same_arrays_other_seed_differs(small) -> None:
    again = generate_dataset("paper", 5, 2.0, 50.0, seed=42, progress=False)
    np.testing.assert_array_equal(again.states, small.states)
    np.testing.assert_array_equal(again.derivatives, small.derivatives)
    assert again.scenarios == small.scenarios
    other = generate_dataset("paper", 5, 2.0, 50.0, seed=43, progress=False)
    assert not np.array_equal(other.states, small.states)


def test_class_subset_gives_the_same_class_data(small) -> None:
    heli = generate_dataset("paper", 5, 2.0, 50.0, seed=42, classes=["helicopter"], progress=False)
    assert heli.class_names == ("helicopter",)
    np.testing.assert_array_equal(heli.labels, np.zeros(5))
    np.testing.assert_array_equal(heli.states, small.states[10:])
    with pytest.raises(ValueError):
        generate_dataset("paper", 5, 2.0, 50.0, seed=42, classes=["blimp"], progress=False)


def test_save_load_round_trip_without_pickles(small, tmp_path: Path) -> None:
    path = save_dataset(small, tmp_path / "d.npz")
    with np.load(path, allow_pickle=False) as z:  # every member loads without pickles
        members = {k: z[k] for k in z.files}
    assert members["states"].dtype == np.float32
    assert members["class_names"].dtype.kind == "U" and members["scenarios"].dtype.kind == "U"
    assert json.loads(str(members["params"]))["quadcopter"]["m"] == 0.5
    ds = load_dataset(path)
    np.testing.assert_array_equal(ds.states, small.states.astype(np.float32))
    np.testing.assert_array_equal(ds.derivatives, small.derivatives.astype(np.float32))
    np.testing.assert_array_equal(ds.time, small.time)
    np.testing.assert_array_equal(ds.labels, small.labels)
    assert ds.class_names == small.class_names and ds.scenarios == small.scenarios
    assert ds.params == small.params and ds.seed == 42 and ds.family == "paper"


def test_same_seed_gives_identical_files(tmp_path: Path) -> None:
    a = save_dataset(generate_dataset("paper", 3, 1.0, 100.0, seed=7, progress=False), tmp_path / "a.npz")
    b = save_dataset(generate_dataset("paper", 3, 1.0, 100.0, seed=7, progress=False), tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    with np.load(a, allow_pickle=False) as za, np.load(b, allow_pickle=False) as zb:
        for key in za.files:
            assert za[key].tobytes() == zb[key].tobytes()


def test_load_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="not found"):
        load_dataset(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(DatasetError, match="not a mavclass dataset") as err:
        load_dataset(junk)
    assert "pickle" not in str(err.value)  # numpy's guess (a pickle) would only confuse
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(DatasetError, match="not a mavclass dataset"):
        load_dataset(other)
    pickled = tmp_path / "pickled.npz"
    with zipfile.ZipFile(pickled, "w") as zf:
        zf.writestr("states.npy", b"garbage")
    with pytest.raises(DatasetError):
        load_dataset(pickled)


def test_paper_families_cover_all_conditions_and_hover_is_still() -> None:
    rng = np.random.default_rng(0)
    for name, conds in CONDITIONS.items():
        b = paper_batch(name, 300, 1.0, 100.0, rng)
        assert set(b.scenarios) == set(conds)
        scen = np.array(b.scenarios)
        if name != "fixed-wing":
            hover = b.states[scen == "hover"]
            assert np.all(hover[:, :, 6:] == 0.0)  # level, no rotation at all
            assert np.all(hover[:, :, 3:5] == 0.0)
            # vertically only float rounding of "4 kT w_hover^2 = m g" remains
            assert np.abs(hover[:, :, 5]).max() < 1e-12
            assert np.abs(hover - hover[:, :1]).max() < 1e-12
            # z-up altitude 10..100 m (5..30 m for disturbed) maps to NED z in [-100, -5]
            assert np.all((b.states[:, 0, 2] <= -5.0) & (b.states[:, 0, 2] >= -100.0))
            climbing = "climb" if name == "quadcopter" else "ascend"
            assert np.all(b.states[scen == climbing][:, 0, 5] < 0)  # climbing = vz up = negative
        else:
            speed = np.linalg.norm(b.states[:, 0, 3:6], axis=1)
            assert np.all((speed > 14.9) & (speed < 25.1))
            assert np.all(b.states[:, 0, 2] < -49.0)


def test_generate_batch_errors() -> None:
    with pytest.raises(ValueError, match="unknown scenario family"):
        generate_batch("aerobatics", "quadcopter", 1, 1.0, 100.0, np.random.default_rng(0))


def test_dataset_cli_writes_file_and_plot(tmp_path: Path) -> None:
    out, png = tmp_path / "tiny.npz", tmp_path / "tiny.png"
    res = CliRunner().invoke(cli, ["dataset", "--family", "paper", "--per-class", "3", "--seconds", "1",
                                   "--rate", "50", "--seed", "5", "--out", str(out), "--plot", str(png),
                                   "--quiet"])
    assert res.exit_code == 0, res.output
    assert "quadcopter" in res.output and "trajectories" in res.output and "MB" in res.output
    ds = load_dataset(out)
    assert ds.states.shape == (9, 50, 12) and ds.seed == 5
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


@pytest.mark.parametrize("args,hint", [
    (["--rate", "30"], "--rate"),
    (["--per-class", "0"], "--per-class"),
    (["--classes", "blimp"], "--classes"),
    (["--family", "nope"], "--family"),
])
def test_dataset_cli_user_errors(tmp_path: Path, args: list[str], hint: str) -> None:
    res = CliRunner().invoke(cli, ["dataset", "--out", str(tmp_path / "x.npz"), "--quiet", *args])
    assert res.exit_code == 2 and hint in res.output
    assert "Traceback" not in res.output and not (tmp_path / "x.npz").exists()


def test_parallel_workers_give_the_same_arrays(small) -> None:
    par = generate_dataset("paper", 5, 2.0, 50.0, seed=42, progress=False, workers=2)
    np.testing.assert_array_equal(par.states, small.states)
    np.testing.assert_array_equal(par.derivatives, small.derivatives)
    assert par.scenarios == small.scenarios and par.params == small.params
    np.testing.assert_array_equal(par.labels, small.labels)
