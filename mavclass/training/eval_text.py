"""The text ``mavclass evaluate`` prints, made from what :mod:`mavclass.training.eval_run` returns."""

from __future__ import annotations

import pandas as pd

from mavclass.telemetry.motion import HORIZONTAL_STILL, MANOEUVRE_SPREAD
from mavclass.training.eval_run import HELD_OUT_KEYS, EvalSettings, WindowEvaluation


def pct(x: float | None) -> str:
    """A share as a percentage, n/a for a missing or NaN one."""
    return "n/a" if x is None or x != x else f"{100 * x:.2f}%"


def header(model: str, train_seed: object, s: EvalSettings, grid_rate: float) -> str:
    """The first line: the model, its training seed and every seed and setting of the test flights."""
    path = f"{s.sim_rate:g} Hz" if s.derivatives == "analytic" else \
        f"telemetry {s.telemetry_rate:g} Hz, loss {s.loss:g}, grid {grid_rate:g} Hz" if s.telemetry_world == "default" \
        else f"telemetry world {s.telemetry_world} (rates drawn per flight), loss {s.loss:g}, grid {grid_rate:g} Hz"
    sizes = f", airframe sizes {s.sizes}" if s.sizes else ""
    return (f"model {model} (trained with seed {train_seed}); test flights: family {s.family} ({s.air} air), "
            f"{s.per_class} per class, seed {s.seed} (data seed {s.data_seed}){sizes}; derivatives {s.derivatives}; "
            f"window {s.window:g} s; {path}")


def headline(summary: dict) -> str:
    """The informative and paper-style accuracies in one line."""
    return (f"informative accuracy {pct(summary['accuracy_informative'])} of {summary['informative_windows']} "
            f"informative windows (ambiguous {pct(summary['ambiguous_share'])}) | paper-style accuracy "
            f"{pct(summary['accuracy_paper_style'])} of {summary['windows']} (static windows: "
            f"{summary['static_windows']}, labelled ambiguous {pct(summary['static_labelled_ambiguous'])})")


def accuracy_cells(by: pd.DataFrame, column: str, names: list[str]) -> str:
    """An accuracy-per-class table as text: one row per ``column`` value, "0.95 (163)" cells."""
    table = by.pivot(index=column, columns="class", values="accuracy_informative")
    counts = by.pivot(index=column, columns="class", values="informative")
    cells = table.map(lambda v: "" if v != v else f"{v:.2f}") + counts.map(lambda v: "" if v != v else f" ({int(v)})")
    return cells[[c for c in names if c in cells.columns]].fillna("").to_string()


def window_report(ev: WindowEvaluation, family: str, names: list[str]) -> str:
    """Tables IV-style reports, the confusion, the breakdowns, the headline and the verdict figures."""
    s = ev.summary
    parts = ["", "Table IV (paper-style: every window labelled by argmin):", s["report_paper_style"].to_string(),
             "", "informative windows (static ones excluded, 'ambiguous' counts as wrong):",
             s["report_informative"].to_string(), "", "confusion (rows true):", s["confusion"].to_string()]
    for by, column, title in (
        (ev.by_scenario, "scenario", "informative accuracy by " + ("mission phase" if family == "missions"
                                                                  else "scenario") + " (informative windows):"),
        (ev.by_manoeuvre, "manoeuvre", "informative accuracy with and without a horizontal manoeuvre (horizontal "
                                       f"velocity spread >= {MANOEUVRE_SPREAD:g} m/s over the window):"),
        (ev.by_horizontal, "horizontal", "informative accuracy of windows that stay horizontally still (ground "
                                         f"speed <= {HORIZONTAL_STILL:g} m/s throughout: take-offs, climbs, "
                                         "landings) and of the rest:")):
        if len(by):
            parts += ["", title, accuracy_cells(by, column, names)]
    parts += ["", headline(s)]
    if "accuracy_coarse" in s:
        rel = s["reliability"]
        parts += [f"verdicts: coarse (fixed-wing vs rotorcraft) {pct(s['accuracy_coarse'])}; rotorcraft windows "
                  f"resolved {pct(s['resolved_share'])}, right where resolved {pct(s['accuracy_resolved'])}; "
                  f"confident errors {pct(s['confident_error_rate'])}; unfamiliar {pct(s['unfamiliar_share'])}; "
                  f"ECE {s['expected_calibration_error']:.4f} (labels at >= 0.9: {pct(rel['share_at_0_9'])} of "
                  f"windows, {pct(rel['accuracy_at_0_9'])} right)",
                  "verdict confusion (rows true, informative windows):", s["verdict_confusion"].to_string()]
    return "\n".join(parts)


def invariance_line(inv: dict) -> str:
    return (f"invariance: labels unchanged after moving every flight by (10 km, -10 km, -1 km): "
            f"{pct(inv['translated_labels_unchanged'])}; after a random yaw turn per flight: "
            f"{pct(inv['rotated_labels_unchanged'])}")


def flights_report(fl: dict) -> str:
    """Whole-flight accuracy, split by manoeuvre, confident flights and calibration."""
    fmt = lambda v: f"{v:.3f}"  # noqa: E731
    parts = ["", f"whole flights ({fl['seconds']:g} s from the mission start, data seed {fl['data_seed']}, "
                 f"telemetry {fl['telemetry_rate']:g} Hz, loss {fl['loss']:g}), labelled as `mavclass label` "
                 "labels a log; share labelled right:", fl["accuracy"].to_string(float_format=fmt)]
    for name in ("with", "without"):
        if f"accuracy_{name}_manoeuvre" in fl:
            parts += [f"flights {name} any window with a horizontal manoeuvre:",
                      fl[f"accuracy_{name}_manoeuvre"].to_string(float_format=fmt)]
    parts += [f"flights labelled with confidence >= {fl['confident_threshold']:g} (where a MISMATCH flag can be "
              "raised):", pd.DataFrame(fl["confident"]).to_string(index=False, float_format=fmt)]
    rel = fl["reliability"]
    parts.append(f"whole-flight calibration: ECE {rel['expected_calibration_error']:.4f}; verdicts at >= 0.9: "
                 f"{pct(rel['share_at_0_9'])} of flights, {pct(rel['accuracy_at_0_9'])} of them right")
    return "\n".join(parts)


def held_out_report(ho: dict) -> str:
    """Inner and outer airframe sizes side by side, with the difference in points."""
    rows = {band: {k: (v if k == "informative_windows" else pct(v)) for k, v in figs.items()}
            for band, figs in ho["bands"].items()}
    rows["outer - inner (points)"] = {k: f"{v:+.2f}" if v == v else "n/a" for k, v in ho["difference_points"].items()}
    table = pd.DataFrame(rows).T[list(HELD_OUT_KEYS)].fillna("")
    note = ("the model was trained on the inner sizes only: the outer ones are held out" if ho["held_out"] else
            f"the model was trained on {ho['trained_on']} sizes, so the outer ones are not held out (train with "
            "airframe_sizes = \"inner\" in the recipe's [data] table for a held-out test)")
    return "\n".join(["", "airframe sizes: inner = the middle of each class's mass range (1/6..5/6, log scale), "
                          "outer = its smallest and largest sixth; fresh flights of each", table.to_string(), note])
