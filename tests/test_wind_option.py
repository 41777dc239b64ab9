"""--wind gusty|calm: the missions family's optional wind, through the library and every command that simulates.

Also the horizontal-manoeuvre breakdown that ``evaluate`` prints next to it.
"""

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.telemetry.motion import (
    HORIZONTAL_STILL,
    MANOEUVRE_SPREAD,
    horizontal_spread,
    max_horizontal_speed,
)
from sim.scenarios import family_wind, generate_batch
from sim.scenarios.missions import fly_missions

torch.set_num_threads(1)


def test_calm_missions_fly_in_still_air_and_gusty_is_the_default():
    # dt = 0.02 s and 1 s recorded (plus the 3 s warm-up): this is about which air is flown, not about
    # integration accuracy, and the step count is the cost
    def fly(wind):
        return fly_missions("helicopter", 3, 1.0, 50.0, np.random.default_rng(4), dt=0.02, wind=wind)

    calm = generate_batch("missions", "helicopter", 3, 1.0, 50.0, np.random.default_rng(4), dt=0.02, wind="calm")
    still = fly(False)
    np.testing.assert_array_equal(calm.states, still.batch.states)
    assert not np.any(still.wind)  # the recorded wind is zero at every sample

    default = generate_batch("missions", "helicopter", 3, 1.0, 50.0, np.random.default_rng(4), dt=0.02)
    gusty = fly(True)
    np.testing.assert_array_equal(default.states, gusty.batch.states)
    assert np.abs(gusty.wind).max() > 0.1
    assert np.isfinite(default.states).all() and np.isfinite(calm.states).all()
    assert not np.array_equal(default.states, calm.states)


def test_wind_values_are_checked():
    assert family_wind("missions", None) == "gusty" and family_wind("paper", None) == "calm"
    assert family_wind("paper", "calm") == "calm"
    with pytest.raises(ValueError, match="missions family"):
        family_wind("paper", "gusty")
    with pytest.raises(ValueError, match="wind must be one of"):
        generate_batch("missions", "quadcopter", 1, 1.0, 50.0, np.random.default_rng(0), wind="stormy")


def test_dataset_records_its_wind(tmp_path):
    from sim.dataset import load_dataset

    runner = CliRunner()
    for wind in ("calm", "gusty"):
        out = tmp_path / f"{wind}.npz"
        res = runner.invoke(cli, ["dataset", "--family", "missions", "--per-class", "1", "--seconds", "1",
                                  "--dt", "0.02", "--sim-rate", "50",  # coarse steps: the wind is the point
                                  "--wind", wind, "--out", str(out), "--quiet", "--workers", "1"])
        assert res.exit_code == 0, res.output
        assert f"({wind} air)" in res.output and load_dataset(out).wind == wind
    res = runner.invoke(cli, ["dataset", "--per-class", "1", "--seconds", "1", "--out", str(tmp_path / "p.npz"),
                              "--quiet", "--workers", "1"])
    assert res.exit_code == 0 and load_dataset(tmp_path / "p.npz").wind == "calm"


@pytest.mark.parametrize("argv", [
    ["dataset", "--family", "paper", "--wind", "gusty", "--out", "x.npz"],
    ["evaluate", "--family", "paper", "--wind", "gusty"],
    ["train", "--family", "paper", "--wind", "gusty"],
    ["sim", "--family", "paper", "--wind", "gusty", "--duration", "1"],
])
def test_gusty_paper_flights_are_a_clean_usage_error(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, argv)
    assert res.exit_code == 2 and "--wind" in res.output and "missions family" in res.output
    assert "Traceback" not in res.output and not list(tmp_path.iterdir())  # nothing written


def test_evaluate_reports_wind_and_manoeuvre_breakdown(tmp_path):
    out = tmp_path / "e.json"
    res = CliRunner().invoke(cli, ["evaluate", "--family", "missions", "--per-class", "2", "--seed", "5",
                                   "--window", "4",  # short flights: the report's structure is the point
                                   "--wind", "calm", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "(calm air)" in res.output and "horizontal manoeuvre" in res.output
    report = json.loads(out.read_text())
    assert report["wind"] == "calm"
    rows = report["by_manoeuvre"]
    assert sum(r["windows"] for r in rows) == report["windows"]
    assert {r["manoeuvre"] for r in rows} <= {"manoeuvring", "no horizontal manoeuvre"}
    still = report["by_horizontal_motion"]
    assert "horizontally still" in res.output
    assert sum(r["windows"] for r in still) == report["windows"]
    assert {r["horizontal"] for r in still} <= {"horizontally still", "moving horizontally"}


def test_max_horizontal_speed_ignores_vertical_motion():
    w = np.zeros((2, 50, 12))
    w[0, :, 5] = -3.0  # a climb at 3 m/s, no horizontal motion
    w[1, :, 3], w[1, 10, 4] = 0.06, 0.08  # a drift, with one sample at 0.1 m/s
    speed = max_horizontal_speed(w)
    np.testing.assert_allclose(speed, [0.0, 0.1], atol=1e-12)
    assert np.all(speed <= HORIZONTAL_STILL)


def test_horizontal_spread_measures_the_velocity_variation():
    t = np.arange(250) / 25.0  # 10 s at 25 Hz
    w = np.zeros((3, t.size, 12))
    w[0, :, 3] = 5.0  # a steady straight leg: no spread, whatever the speed
    w[0, :, 5] = np.linspace(-2, 2, t.size)  # vertical motion does not count
    w[1, :, 3] = 2.0 * np.cos(0.4 * np.pi * t)  # two circles at 2 m/s: spread sqrt(2^2/2 + 2^2/2) = 2
    w[1, :, 4] = 2.0 * np.sin(0.4 * np.pi * t)
    w[2, :, 3] = np.where(t < 5.0, 0.0, 1.0)  # a step from 0 to 1 m/s: std 0.5
    spread = horizontal_spread(w)
    np.testing.assert_allclose(spread, [0.0, 2.0, 0.5], atol=1e-6)
    assert spread[0] < MANOEUVRE_SPREAD <= spread[1]
