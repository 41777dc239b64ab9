"""``mavclass evaluate`` as library calls: the window set, invariance, sweeps, whole flights, held-out sizes.

Every part is seeded from the one evaluation seed (flights with seed +
:data:`~mavclass.training.sources.EVAL_SEED_OFFSET`, apart from any training
seed); the command only parses options and prints what these return
(:mod:`mavclass.training.eval_text`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from mavclass.model.classifier import Classification, Classifier
from mavclass.training.evaluation import (
    accuracy_by_horizontal_motion,
    accuracy_by_manoeuvre,
    accuracy_by_scenario,
    evaluate,
    summarise,
)
from mavclass.training.sources import (
    EVAL_SEED_OFFSET,
    LabelledWindows,
    evaluation_windows,
    moved_flights,
    simulate,
)

WINDOW_SWEEP = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)
SWEEP_KEYS = ("accuracy_informative", "ambiguous_share", "accuracy_paper_style")
RATE_SWEEP = (4.0, 8.0, 12.5, 25.0, 50.0)
LOSS_SWEEP = (0.0, 0.1, 0.2, 0.3, 0.5)
HELD_OUT_KEYS = ("accuracy_informative", "accuracy_coarse", "resolved_share", "accuracy_resolved",
                 "confident_error_rate", "informative_windows")
RECORD_KEYS = ("windows", "informative_windows", "static_windows", "accuracy_informative", "ambiguous_share",
               "accuracy_labelled", "accuracy_paper_style", "static_labelled_ambiguous", "accuracy_coarse",
               "resolved_share", "accuracy_resolved", "confident_error_rate", "unfamiliar_share",
               "expected_calibration_error", "reliability", "verdict_confusion")


@dataclass(frozen=True)
class EvalSettings:
    """What to test on: the family and its air, flights per class, seed, path, window, rates, loss."""

    family: str
    per_class: int
    seed: int
    derivatives: str  # analytic (paper protocol) | estimated (telemetry path)
    window: float
    air: str
    sim_rate: float = 100.0  # Hz, simulator samples on the analytic path (divides 100)
    telemetry_rate: float = 25.0  # Hz, MAVLink message rate on the telemetry path
    loss: float = 0.0
    sizes: str | None = None  # a band of airframe sizes (sim.airframes.ranges.SIZE_BANDS), None: all
    telemetry_world: str = "default"  # default | autopilot (sim.mavlink.autopilot_world; draws its own rates)

    @property
    def data_seed(self) -> int:
        return self.seed + EVAL_SEED_OFFSET

    def flight_seconds(self, window: float | None = None) -> float:
        """Seconds simulated per flight: the window, +2 s for the telemetry path's edges."""
        w = window or self.window
        return w if self.derivatives == "analytic" else w + 2.0

    def simulate(self, names: list[str], seconds: float | None = None, derivatives: str | None = None) -> list:
        """The test flights (same seed, so the same flights for every part that asks)."""
        analytic = (derivatives or self.derivatives) == "analytic"
        secs = seconds or (self.window if analytic else self.window + 2.0)
        return simulate(self.family, self.per_class, secs, self.sim_rate if analytic else 100.0, self.data_seed,
                        names, self.air, sizes=self.sizes)

    def windows(self, clf: Classifier, batches: list, window: float | None = None, derivatives: str | None = None,
                telemetry_rate: float | None = None, loss: float | None = None,
                flight_seconds: float | None = None) -> LabelledWindows:
        """Labelled windows of ``batches`` on this path (or another, for the sweeps)."""
        return evaluation_windows(self.family, self.per_class, self.seed, derivatives or self.derivatives,
                                  window or self.window, clf.class_names, sim_rate=self.sim_rate, grid_rate=clf.rate,
                                  telemetry_rate=telemetry_rate or self.telemetry_rate,
                                  loss=self.loss if loss is None else loss, flight_seconds=flight_seconds,
                                  batches=batches, sizes=self.sizes, telemetry_world=self.telemetry_world)


class SettingsError(ValueError):
    """Evaluation settings that cannot go together; ``option`` names the command-line option to blame."""

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        super().__init__(message)


def check_settings(s: EvalSettings, model_window: float, flight_seconds: float | None = None,
                   held_out: bool = False) -> None:
    """Refuse, before anything is simulated, what cannot be run (:class:`SettingsError`)."""
    if s.derivatives == "analytic" and s.loss:
        raise SettingsError("--loss", "packet loss needs the telemetry path (--derivatives estimated)")
    if s.derivatives == "analytic" and s.telemetry_world != "default":
        raise SettingsError("--telemetry-world", "a telemetry world needs the telemetry path (--derivatives estimated)")
    if flight_seconds is not None and s.family != "missions":
        raise SettingsError("--flight-seconds", "whole flights need the missions family (they fly from the mission start)")
    if flight_seconds is not None and flight_seconds < model_window:
        raise SettingsError("--flight-seconds", f"flights must be at least one window ({model_window:g} s) long")
    if held_out and s.family != "missions":
        raise SettingsError("--held-out-sizes", "airframe sizes vary in the missions family only (randomised airframes)")
    if s.derivatives == "analytic" and abs(100.0 / s.sim_rate - round(100.0 / s.sim_rate)) > 1e-9:
        raise SettingsError("--sim-rate", f"the analytic path samples the simulator's 100 Hz steps: the rate must "
                                          f"divide 100 Hz (100, 50, 25, 20, 10, ...), got {s.sim_rate:g}")


@dataclass
class WindowEvaluation:
    """The window set classified: summary, per-window results and the accuracy breakdowns."""

    summary: dict
    result: Classification
    windows: LabelledWindows
    flights: list
    by_scenario: pd.DataFrame = field(default_factory=pd.DataFrame)
    by_manoeuvre: pd.DataFrame = field(default_factory=pd.DataFrame)
    by_horizontal: pd.DataFrame = field(default_factory=pd.DataFrame)


def evaluate_windows(clf: Classifier, s: EvalSettings) -> WindowEvaluation:
    """Classify one window per fresh flight and break the accuracy down by phase and motion."""
    flights = s.simulate(clf.class_names)
    lw = s.windows(clf, flights)
    summary, result = evaluate(clf, lw)
    return WindowEvaluation(summary, result, lw, flights, accuracy_by_scenario(result, lw),
                            accuracy_by_manoeuvre(result, lw), accuracy_by_horizontal_motion(result, lw))


def record(clf: Classifier, s: EvalSettings, ev: WindowEvaluation) -> dict:
    """The JSON record of a window evaluation (the other parts add their keys)."""
    analytic = s.derivatives == "analytic"
    summary = ev.summary
    return {
        "model": str(clf.path), "model_training_seed": clf.bundle.training.get("seed"), "seed": s.seed,
        "data_seed": s.data_seed, "family": s.family, "wind": s.air, "per_class": s.per_class,
        "derivatives": s.derivatives, "window_seconds": s.window,
        "rate": s.sim_rate if analytic else s.telemetry_rate,  # kept for older readers: the next two say which
        "sim_rate": s.sim_rate if analytic else 100.0, "telemetry_rate": None if analytic else s.telemetry_rate,
        "grid_rate": s.sim_rate if analytic else clf.rate,
        "loss": s.loss, "telemetry_world": None if analytic else s.telemetry_world, "gamma": clf.gamma, "min_loss_gap": clf.bundle.min_loss_gap,
        **{k: summary[k] for k in RECORD_KEYS if k in summary},
        "calibration": clf.calibration.to_dict(),
        "report": summary["report_paper_style"], "report_informative": summary["report_informative"],
        "confusion": summary["confusion"],
        "by_scenario": ev.by_scenario.to_dict(orient="records"),
        "by_manoeuvre": ev.by_manoeuvre.to_dict(orient="records"),
        "by_horizontal_motion": ev.by_horizontal.to_dict(orient="records"),
    }


def invariance(clf: Classifier, s: EvalSettings, ev: WindowEvaluation) -> dict:
    """Labels of the same flights 10 km north, 10 km west, 1 km higher, and each turned by a random yaw."""
    yaw = np.random.default_rng(s.seed + 2).uniform(-np.pi, np.pi, s.per_class)
    labels = ev.result.labels
    out: dict = {}
    for what, shift, turn in (("translated", np.array([10e3, -10e3, -1e3]), 0.0), ("rotated", np.zeros(3), yaw)):
        moved = clf.classify(s.windows(clf, moved_flights(ev.flights, shift, turn)).windows).labels
        same = [a == b for a, b in zip(moved, labels, strict=False)]
        out[f"{what}_labels_unchanged"] = float(np.mean(same))
        out[f"{what}_all_unchanged"] = bool(len(moved) == len(labels) and all(same))
    return out


def _sweep(clf: Classifier, param: str, values: tuple[float, ...], windows_for) -> pd.DataFrame:
    """One accuracy row per value of ``param``; ``windows_for(value)`` gives the labelled windows."""
    rows = []
    for v in values:
        lw = windows_for(v)
        summary = summarise(clf.classify(lw.windows), lw)
        rows.append({param: v, **{k: summary[k] for k in SWEEP_KEYS}})
    return pd.DataFrame(rows)


def sweeps(clf: Classifier, s: EvalSettings, ev: WindowEvaluation | None = None
           ) -> tuple[dict[str, pd.DataFrame], str]:
    """Accuracy against window length, telemetry rate and packet loss; and why the telemetry sweeps were
    skipped ("" when they ran). The flights of ``ev`` are reused where the sweeps would simulate the same
    ones again (same seed, length and path)."""
    longest = s.flight_seconds(max(WINDOW_SWEEP))
    same = ev is not None and longest == s.flight_seconds()
    flights = ev.flights if same else s.simulate(clf.class_names, longest)
    out = {"window": _sweep(clf, "window_seconds", WINDOW_SWEEP,
                            lambda w: s.windows(clf, flights, window=w, flight_seconds=longest))}
    try:
        if ev is not None and s.derivatives == "estimated":
            est = ev.flights
        elif s.derivatives == "estimated" and longest == s.window + 2.0:
            est = flights
        else:
            est = s.simulate(clf.class_names, s.window + 2.0, "estimated")
        out["rate"] = _sweep(clf, "telemetry_rate", RATE_SWEEP,
                             lambda r: s.windows(clf, est, derivatives="estimated", telemetry_rate=r))
        out["loss"] = _sweep(clf, "packet_loss", LOSS_SWEEP,
                             lambda p: s.windows(clf, est, derivatives="estimated", loss=p))
    except (ImportError, RuntimeError, ValueError) as exc:
        return out, str(exc)
    return out, ""


def held_out_sizes(clf: Classifier, s: EvalSettings) -> dict:
    """The same figures on airframes from the middle of each class's mass range ("inner", 1/6..5/6 on a log
    scale) and from its ends ("outer": the smallest and largest sixth), fresh flights of each.

    A real held-out test needs a model trained on the inner band only (a recipe with
    ``airframe_sizes = "inner"``); ``trained_on`` says what this model's training record holds.
    """
    trained = clf.bundle.training.get("data", {}).get("airframe_sizes") or "all"
    out: dict = {"trained_on": trained, "held_out": trained == "inner", "bands": {}}
    for band in ("inner", "outer"):
        summary = evaluate_windows(clf, replace(s, sizes=band)).summary
        out["bands"][band] = {k: summary.get(k, float("nan")) for k in HELD_OUT_KEYS}
    inner, outer = out["bands"]["inner"], out["bands"]["outer"]
    out["difference_points"] = {k: 100 * (outer[k] - inner[k]) for k in HELD_OUT_KEYS[:-1]}
    return out


def whole_flights(clf: Classifier, s: EvalSettings, seconds: float) -> dict:
    """Whole missions flights of ``seconds`` from the mission start, labelled as ``mavclass label`` labels a
    log: accuracy (all, with and without a horizontal manoeuvre), confident flights and calibration."""
    from mavclass.training.evaluation import (
        confident_flights,
        flight_accuracy,
        flight_calibration,
        flight_labels,
    )
    from mavclass.verdicts.verdict import DEFAULT_CONFIG

    data_seed = s.data_seed + 3  # apart from the window set's flights
    batches = simulate("missions", s.per_class, seconds, 100.0, data_seed, clf.class_names, s.air,
                       start="beginning", sizes=s.sizes)
    flights = flight_labels(clf, batches, np.random.default_rng(data_seed + 1), s.telemetry_rate, s.loss,
                            telemetry_world=s.telemetry_world)
    out: dict = {"seconds": seconds, "data_seed": data_seed, "telemetry_rate": s.telemetry_rate, "loss": s.loss,
                 "accuracy": flight_accuracy(flights),
                 "manoeuvring_windows_per_flight": float(flights["manoeuvring"].mean()) if len(flights) else None}
    for name, part in (("with", flights[flights["manoeuvring"] > 0]), ("without", flights[flights["manoeuvring"] == 0])):
        if len(part):
            out[f"accuracy_{name}_manoeuvre"] = flight_accuracy(part)
    out["confident_threshold"] = DEFAULT_CONFIG.confident
    out["confident"] = confident_flights(flights, DEFAULT_CONFIG.confident).to_dict(orient="records")
    rel = flight_calibration(flights)
    out["reliability"] = rel
    out["expected_calibration_error"] = rel["expected_calibration_error"]
    return out
