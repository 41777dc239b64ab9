"""Fit a model's confidence calibration on held-out simulated flights (``mavclass calibrate``).

The flights are drawn with seeds ``seed + CALIBRATION_SEED_OFFSET``, apart from
training seeds and from evaluation seeds (``EVAL_SEED_OFFSET``), whole from the
mission start as logs run, through the telemetry path at drawn message rates
and packet loss, cut into windows every half window as ``mavclass label``
cuts logs, and gated by the same validity gate. See :mod:`mavclass.verdicts.calibration`
for what is fitted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from mavclass.telemetry.state import POSITION
from mavclass.telemetry.trim import trim_rows
from mavclass.training.sources import TelemetrySettings, simulate, telemetry_windows
from mavclass.verdicts.calibration import (
    Calibration,
    fit_coarse_ratio,
    fit_flight_exponent,
    fit_temperature,
    residual_limits,
)
from mavclass.verdicts.evidence import covered_windows
from mavclass.verdicts.trim_evidence import TrimFit, fit_se_scale, fit_wind_fraction, pool_flight
from mavclass.verdicts.validity import gate_windows, ground_reference, ground_seen
from mavclass.verdicts.verdict import DEFAULT_CONFIG

CALIBRATION_SEED_OFFSET = 3_333_333


def calibration_windows(class_names: list[str], per_class: int, seed: int, flight_seconds: float,
                        window_seconds: float, grid_rate: float, family: str = "missions",
                        rates: tuple[float, float] = (4.0, 50.0), loss: tuple[float, float] = (0.0, 0.3),
                        telemetry_world: str = "default", batches: list | None = None):
    """Labelled windows (every half window) of held-out whole flights, their data seed and the flights
    (pass ``batches`` back to send the same flights through another telemetry world)."""
    data_seed = seed + CALIBRATION_SEED_OFFSET
    start = "beginning" if family == "missions" else "random"
    if batches is None:
        batches = simulate(family, per_class, flight_seconds, 100.0, data_seed, class_names, start=start)
    settings = TelemetrySettings(window_seconds=window_seconds, grid_rate=grid_rate, rates=rates, loss=loss,
                                 groups=4, hop=window_seconds / 2, world=telemetry_world)
    lw = telemetry_windows(batches, class_names, settings, np.random.default_rng(data_seed + 1),
                           {"family": family, "data_seed": data_seed})
    return lw, data_seed, batches


def _trim_fits(lw, use: np.ndarray, names: list[str]) -> list[tuple[TrimFit, str]]:
    """Each held-out rotorcraft flight's roll-trim fit with its true class."""
    # each flight's lowest point, as a log's track gives it (the flights start on the ground)
    down = np.asarray(lw.windows.states[..., POSITION][..., 2], dtype=float).max(axis=1)
    ground = pd.Series(down).groupby(lw.groups).transform("max").to_numpy()
    rows = trim_rows(lw.windows.states, lw.windows.derivatives, lw.windows.rate, ground)
    t_start = np.asarray(lw.windows.t_start, dtype=float)
    rotor = [names.index(c) for c in DEFAULT_CONFIG.rotorcraft if c in names]
    out = []
    for g in np.unique(lw.groups[use & np.isin(lw.labels, rotor)]):
        idx = np.nonzero(use & (lw.groups == g))[0]
        fit = pool_flight(rows, idx, t_start, float(lw.windows.seconds)).fit()
        if fit is not None:
            out.append((fit, names[int(lw.labels[idx[0]])]))
    return out


def _trim_calibration(lw, use: np.ndarray, names: list[str], log_fits: list[tuple[TrimFit, str]]
                      ) -> tuple[float, float]:
    """(se scale, wind fraction) of the roll-trim evidence: the scale from held-out simulated
    multirotors (true trim zero), the wind fraction so that no held-out rotorcraft flight,
    simulated or from the labelled logs, is confidently wrong by its trim alone."""
    if "quadcopter" not in names or "helicopter" not in names:
        return 0.0, 0.0
    sim_fits = _trim_fits(lw, use, names)
    scale = fit_se_scale([f for f, c in sim_fits if c == "quadcopter"])
    fits = [(f.scaled(scale), c) for f, c in sim_fits + log_fits]
    return scale, fit_wind_fraction([f for f, _ in fits], [c == "helicopter" for _, c in fits])


def log_calibration_losses(classifier, truth_csv: str, hop: float = 0.5) -> tuple[np.ndarray, np.ndarray, dict]:
    """Losses and true class indices of the valid, informative windows of labelled logs (a
    ``file,class`` CSV, files relative to it, e.g. written by scripts/sitl_flights.py): real
    autopilot output (estimator, AHRS, rate loops) beside the simulator's, for the residual limits
    and the coarse ratio. Rows of other classes (vtol) are skipped."""
    import pandas as pd

    from mavclass.telemetry.logfile import read_log
    from mavclass.telemetry.windows import build_windows

    names = list(classifier.class_names)
    table = pd.read_csv(truth_csv)
    if not {"file", "class"} <= set(table.columns):
        raise ValueError(f"{truth_csv}: expected columns file,class")
    base = Path(truth_csv).resolve().parent
    losses, truth, used, fits = [], [], 0, []
    for file, cls in zip(table["file"], table["class"], strict=True):
        if cls not in names:
            continue
        path = Path(file) if Path(file).is_absolute() else base / file
        if not path.exists():
            raise ValueError(f"{truth_csv}: no such log {path}")
        for track in read_log(path).values():
            wb = build_windows(track, classifier.window_seconds, classifier.rate,
                               hop=classifier.window_seconds * hop)
            if not len(wb):
                continue
            res = classifier.classify(wb)
            gate = gate_windows(wb, track)
            keep = np.asarray(res.informative, bool) & np.array([not g for g in gate]) & np.isfinite(res.losses).all(1)
            losses.append(res.losses[keep])
            truth.append(np.full(int(keep.sum()), names.index(cls)))
            if cls in DEFAULT_CONFIG.rotorcraft and keep.any():
                rows = trim_rows(wb.states, wb.derivatives, wb.rate, ground_reference(track), ground_seen(track) is True)
                fit = pool_flight(rows, np.nonzero(keep)[0], np.asarray(wb.t_start, float), wb.seconds).fit()
                if fit is not None:
                    fits.append((fit, cls))
        used += 1
    if not losses:
        return np.zeros((0, len(names))), np.zeros(0, int), {"logs": 0, "trim_fits": []}
    return (np.concatenate(losses), np.concatenate(truth),
            {"logs": used, "truth": str(truth_csv), "trim_fits": fits})


def _judged(classifier, lw) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """(use mask, losses, true class indices, gate reasons) of a calibration set's windows: the
    informative ones the validity gate lets through, with finite losses."""
    result = classifier.classify(lw.windows)
    gate = gate_windows(lw.windows)
    use = np.asarray(result.informative, bool) & np.array([not g for g in gate]) & np.isfinite(result.losses).all(1)
    return use, result.losses[use], lw.labels[use], gate


def fit_calibration(classifier, per_class: int = 150, seed: int = 0, flight_seconds: float = 60.0,
                    family: str = "missions", split_classes: tuple[str, ...] = DEFAULT_CONFIG.rotorcraft,
                    telemetry_world: str = "default", log_truth: str | None = None,
                    limits_world: str | None = None) -> Calibration:
    """The calibration of ``classifier`` (a loaded :class:`~mavclass.model.classifier.Classifier`);
    ``telemetry_world`` "autopilot" fits it on flights through :mod:`sim.mavlink.autopilot_world`;
    ``log_truth``: a ``file,class`` CSV of labelled logs (SITL flights) whose windows join the
    residual limits and the coarse ratio (temperatures and exponents stay the simulator's);
    ``limits_world``: the same flights also go through this telemetry world (``"autopilot"``: its
    estimator, AHRS and the airframe wobble real flights show) and their windows join the residual
    limits and the coarse ratio alike, so that "unfamiliar" means beyond what real autopilot output
    carries, not beyond the simulator's clean truth."""
    names = classifier.class_names
    lw, data_seed, batches = calibration_windows(names, per_class, seed, flight_seconds,
                                                 classifier.window_seconds, classifier.rate, family,
                                                 telemetry_world=telemetry_world)
    use, losses, truth, gate = _judged(classifier, lw)
    if len(np.unique(truth)) < len(names):
        raise ValueError("calibration flights gave no informative window of some class; use more flights")
    temperature = fit_temperature(losses, truth, classifier.gamma)
    log_losses, log_truth_idx, log_info = (log_calibration_losses(classifier, log_truth) if log_truth
                                           else (np.zeros((0, len(names))), np.zeros(0, int), {"trim_fits": []}))
    clean = residual_limits(np.concatenate([losses, log_losses]), np.concatenate([truth, log_truth_idx]), names)
    if limits_world:
        lw_extra, _, _ = calibration_windows(names, per_class, seed, flight_seconds, classifier.window_seconds,
                                             classifier.rate, family, telemetry_world=limits_world, batches=batches)
        _, extra_losses, extra_truth, _ = _judged(classifier, lw_extra)
        log_losses = np.concatenate([log_losses, extra_losses])
        log_truth_idx = np.concatenate([log_truth_idx, extra_truth])
        log_info["limits_world"] = {"telemetry_world": limits_world, "windows": int(len(extra_truth))}
    limits = residual_limits(np.concatenate([losses, log_losses]), np.concatenate([truth, log_truth_idx]), names)
    best = np.argmin(losses, axis=1)
    familiar = losses[np.arange(len(best)), best] <= np.array([limits[names[b]] for b in best])
    groups = lw.groups[use]
    t_start = np.asarray(lw.windows.t_start)[use]
    means, covered, flight_truth = [], [], []
    for g in np.unique(groups):
        sel = (groups == g) & familiar
        if sel.any():
            means.append(losses[sel].mean(0))
            covered.append(covered_windows(t_start[sel], classifier.window_seconds))
            flight_truth.append(int(truth[sel][0]))
    means_a, covered_a, flight_truth_a = np.asarray(means), np.asarray(covered), np.asarray(flight_truth)
    exponent = fit_flight_exponent(means_a, covered_a, flight_truth_a, classifier.gamma, temperature)
    split = [names.index(c) for c in split_classes if c in names]
    split_t, split_a = temperature, exponent
    if len(split) >= 2:  # the split inside the group: its own windows and flights only
        win = np.isin(truth, split)
        remap = {c: k for k, c in enumerate(split)}
        split_t = fit_temperature(losses[win][:, split], np.array([remap[t] for t in truth[win]]), classifier.gamma)
        fl = np.isin(flight_truth_a, split)
        split_a = fit_flight_exponent(means_a[fl][:, split], covered_a[fl],
                                      np.array([remap[t] for t in flight_truth_a[fl]]), classifier.gamma, split_t)
    trim_scale, wind_fraction = _trim_calibration(lw, use, names, log_info.pop("trim_fits", []))
    coarse = fit_coarse_ratio(np.concatenate([losses, log_losses]), np.concatenate([truth, log_truth_idx]), names,
                              split_classes)
    return Calibration(
        trim_se_scale=trim_scale, trim_wind_fraction=wind_fraction, coarse_ratio=coarse,
        window_temperature=temperature, flight_exponent=exponent, floor=1.0 / (len(means) + 1),
        residual_limit=limits, clean_limit=clean if limits_world else {},
        split_classes=[names[i] for i in split] if len(split) >= 2 else [],
        split_temperature=split_t, split_exponent=split_a,
        fitted_on={"family": family, "per_class": per_class, "seed": seed, "data_seed": data_seed,
                   "flight_seconds": flight_seconds, "windows": int(use.sum()), "flights": len(means),
                   "telemetry_rates": [4.0, 50.0], "loss": [0.0, 0.3],
                   "gated_out": int(sum(bool(g) for g in gate)),
                   **({"log_windows": int(len(log_truth_idx)), **log_info} if log_truth or limits_world else {}),
                   **({"telemetry_world": telemetry_world} if telemetry_world != "default" else {})},
    )
