"""Scores of a classifier on labelled windows: the paper's tables and the two headline numbers.

- ``accuracy_informative``: share of informative windows (motion in the data)
  labelled with their true class; ``ambiguous_share``: share of informative
  windows the classifier left ambiguous (counted as not correct above;
  ``accuracy_labelled`` leaves them out instead).
- ``accuracy_paper_style``: every window gets argmin of its losses, as in the
  paper, static or not.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mavclass.model.classifier import AMBIGUOUS, Classification, Classifier
from mavclass.telemetry.motion import HORIZONTAL_STILL, max_horizontal_speed, not_wing_borne
from mavclass.training.noise import PAPER_LEVELS, add_paper_noise, component_std
from mavclass.training.sources import LabelledWindows
from mavclass.verdicts.calibration import Calibration, reliability
from mavclass.verdicts.verdict import (
    DEFAULT_CONFIG,
    ROTORCRAFT,
    VerdictConfig,
    is_confident_error,
    judge_windows,
)


def classification_report(truth: list[str], pred: list[str], class_names: list[str]) -> pd.DataFrame:
    """Precision, recall, F1 and support per class plus an accuracy row (the paper's Table IV)."""
    truth_a = np.asarray(truth, dtype=object)
    pred_a = np.asarray(pred, dtype=object)
    rows = {}
    for name in class_names:
        tp = np.sum((pred_a == name) & (truth_a == name))
        n_pred = np.sum(pred_a == name)
        n_true = np.sum(truth_a == name)
        prec = tp / n_pred if n_pred else 0.0
        rec = tp / n_true if n_true else 0.0
        f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
        rows[name] = {"precision": prec, "recall": rec, "f1": f1, "support": int(n_true)}
    acc = float(np.mean(pred_a == truth_a)) if len(truth_a) else float("nan")
    rows["accuracy"] = {"precision": np.nan, "recall": np.nan, "f1": acc, "support": int(len(truth_a))}
    return pd.DataFrame(rows).T[["precision", "recall", "f1", "support"]]


def confusion_matrix(truth: list[str], pred: list[str], class_names: list[str]) -> pd.DataFrame:
    """Counts, rows = true class, columns = predicted (plus 'ambiguous' when present)."""
    extra = [v for v in (ROTORCRAFT, AMBIGUOUS, "invalid", "unfamiliar") if v in pred]
    cols = list(class_names) + extra
    m = pd.DataFrame(0, index=list(class_names), columns=cols)
    for t, p in zip(truth, pred, strict=True):
        m.loc[t, p] += 1
    return m


def coarse(name: str, config: VerdictConfig = DEFAULT_CONFIG) -> str:
    """A class or verdict at the coarse level: ``rotorcraft`` for either rotorcraft class."""
    return ROTORCRAFT if name in config.rotorcraft else name


def verdict_scores(result: Classification, lw: LabelledWindows, gamma: float, calibration: Calibration | None,
                   config: VerdictConfig = DEFAULT_CONFIG) -> dict:
    """Scores of the verdicts users get (issue 12 keys), over the informative windows.

    ``accuracy_coarse``: the verdict is on the right side of fixed-wing vs rotorcraft;
    ``resolved_share``: true rotorcraft windows given a class rather than ``rotorcraft``;
    ``accuracy_resolved``: of those, right; ``confident_error_rate``: confident errors as
    :func:`mavclass.verdicts.verdict.is_confident_error` defines them (the definition ``label --truth``
    counts too); ``expected_calibration_error`` of the best class's
    calibrated probability; unfamiliar windows count as wrong everywhere.
    """
    names = lw.class_names
    inf = np.asarray(result.informative, dtype=bool)
    verdicts = judge_windows(result.losses, inf, [""] * len(inf), names, gamma, calibration, config,
                             not_wing_borne(lw.windows.states))
    truth = np.asarray([names[i] for i in lw.labels], dtype=object)
    labels = np.asarray(verdicts.labels, dtype=object)
    conf = np.asarray(verdicts.confidences, dtype=float)
    t, v, c = truth[inf], labels[inf], conf[inf]
    coarse_right = np.array([coarse(a, config) == coarse(b, config) for a, b in zip(v, t, strict=True)], dtype=bool)
    rotor = np.array([x in config.rotorcraft for x in t], dtype=bool)
    rotor_side = rotor & np.array([coarse(x, config) == ROTORCRAFT for x in v], dtype=bool)
    resolved = rotor_side & np.array([x in names for x in v], dtype=bool)
    confident_errors = np.array([is_confident_error(a, x, b, config) for a, x, b in zip(v, c, t, strict=True)],
                                dtype=bool)
    best_p = verdicts.probabilities[inf].max(1) if inf.any() else np.zeros(0)
    best = np.asarray(names, dtype=object)[verdicts.probabilities[inf].argmax(1)] if inf.any() else np.zeros(0, object)
    calib = reliability(best_p, best == t)

    def mean(mask: np.ndarray) -> float:
        return float(mask.mean()) if mask.size else float("nan")

    return {
        "accuracy_coarse": mean(coarse_right),
        "resolved_share": float(resolved.sum() / rotor_side.sum()) if rotor_side.any() else float("nan"),
        "accuracy_resolved": float((v[resolved] == t[resolved]).mean()) if resolved.any() else float("nan"),
        "confident_error_rate": mean(confident_errors),
        "unfamiliar_share": mean(v == "unfamiliar"),
        "expected_calibration_error": calib["expected_calibration_error"],
        "reliability": calib,
        "verdict_confusion": confusion_matrix(list(t), list(v), names) if len(t) else pd.DataFrame(),
    }


def summarise(result: Classification, lw: LabelledWindows, gamma: float | None = None,
              calibration: Calibration | None = None) -> dict:
    """The headline numbers and per-class reports for one classified set (with verdict scores given gamma)."""
    names = lw.class_names
    truth = [names[i] for i in lw.labels]
    labels = np.asarray(result.labels, dtype=object)
    paper = np.asarray(result.paper_labels, dtype=object)
    truth_a = np.asarray(truth, dtype=object)
    inf = np.asarray(result.informative, dtype=bool)
    n_inf = int(inf.sum())
    amb = labels == AMBIGUOUS
    extra = verdict_scores(result, lw, gamma, calibration) if gamma is not None and n_inf else {}
    return {
        **extra,
        "windows": int(len(truth)),
        "informative_windows": n_inf,
        "static_windows": int(len(truth) - n_inf),
        "accuracy_informative": float(np.mean(labels[inf] == truth_a[inf])) if n_inf else float("nan"),
        "accuracy_labelled": float(np.mean(labels[inf & ~amb] == truth_a[inf & ~amb])) if (inf & ~amb).any() else float("nan"),
        "ambiguous_share": float(np.mean(amb[inf])) if n_inf else float("nan"),
        "accuracy_paper_style": float(np.mean(paper == truth_a)) if len(truth) else float("nan"),
        "static_labelled_ambiguous": float(np.mean(amb[~inf])) if n_inf < len(truth) else float("nan"),
        "report_paper_style": classification_report(truth, list(paper), names),
        "report_informative": classification_report(list(truth_a[inf]), list(labels[inf]), names),
        "confusion_paper_style": confusion_matrix(truth, list(paper), names),
        "confusion": confusion_matrix(truth, list(labels), names),
    }


def scenario_of(source: str) -> str:
    """The scenario or mission phase a simulated window comes from, from its source name.

    ``sim:<airframe>:<i>:<scenario>[#...]``; a mission scenario ``mission:<kind>@<phase>``
    gives its phase (cruise, hold, takeoff, ...), where the accuracy differences are.
    """
    parts = str(source).split(":", 3)
    if len(parts) < 4 or parts[0] != "sim":
        return "?"
    name = parts[3].split("#", 1)[0]
    return name.rsplit("@", 1)[-1] if name.startswith("mission:") else name


def accuracy_by(result: Classification, lw: LabelledWindows, column: str, keys: list[str]) -> pd.DataFrame:
    """Informative accuracy per true class and per value of ``keys`` (one per window), with window counts."""
    names = lw.class_names
    df = pd.DataFrame({
        "class": [names[i] for i in lw.labels],
        column: keys,
        "informative": np.asarray(result.informative, dtype=bool),
        "correct": np.asarray(result.labels, dtype=object) == np.asarray([names[i] for i in lw.labels], dtype=object),
    })
    rows = []
    for (cls, key), g in df.groupby(["class", column], sort=True):
        inf = g[g.informative]
        rows.append({"class": cls, column: key, "windows": len(g), "informative": len(inf),
                     "accuracy_informative": float(inf.correct.mean()) if len(inf) else float("nan")})
    return pd.DataFrame(rows, columns=["class", column, "windows", "informative", "accuracy_informative"])


def accuracy_by_scenario(result: Classification, lw: LabelledWindows) -> pd.DataFrame:
    """Informative accuracy per true class and scenario (or mission phase), with window counts.

    Shows where the errors are, e.g. rotorcraft holding in gusty air against flying legs.
    """
    keys = [scenario_of(s) for s in lw.windows.source] if lw.windows.source else ["?"] * len(lw)
    return accuracy_by(result, lw, "scenario", keys)


MANOEUVRING = "manoeuvring"
STRAIGHT_OR_STILL = "no horizontal manoeuvre"


def accuracy_by_manoeuvre(result: Classification, lw: LabelledWindows) -> pd.DataFrame:
    """Informative accuracy per true class, for windows with and without a horizontal manoeuvre.

    A window manoeuvres when its horizontal velocity spread reaches
    :data:`mavclass.telemetry.motion.MANOEUVRE_SPREAD`; judged from the data alone. Hovers,
    vertical climbs and descents and steady straight legs fall below it: there an
    autopilot-flown quadcopter and helicopter differ only through the unknown wind.
    """
    keys = [MANOEUVRING if m else STRAIGHT_OR_STILL for m in lw.windows.manoeuvring]
    return accuracy_by(result, lw, "manoeuvre", keys)


HORIZONTALLY_STILL = "horizontally still"
MOVING_HORIZONTALLY = "moving horizontally"


def accuracy_by_horizontal_motion(result: Classification, lw: LabelledWindows) -> pd.DataFrame:
    """Informative accuracy per true class, for windows whose horizontal ground speed never exceeds
    :data:`mavclass.telemetry.motion.HORIZONTAL_STILL` (take-offs, climbs, landings: in calm air the two
    rotorcraft fly them alike) and for the rest; judged from the data alone."""
    still = max_horizontal_speed(lw.windows.states) <= HORIZONTAL_STILL
    return accuracy_by(result, lw, "horizontal", [HORIZONTALLY_STILL if s else MOVING_HORIZONTALLY for s in still])


def flight_labels(classifier: Classifier, batches: list, rng: np.random.Generator, telemetry_rate: float = 25.0,
                  loss: float = 0.0, telemetry_world: str = "default") -> pd.DataFrame:
    """One row per simulated flight: the verdict ``mavclass label`` gives it (``telemetry_world``: see
    :func:`mavclass.telemetry.fastpath.tracks_from_batch`).

    Each flight becomes telemetry, windows every half window (as ``label``
    cuts logs), and :func:`mavclass.labelling.fleet.summarise_track` makes its
    verdict, so this scores the very aggregation users get on their logs.
    """
    from mavclass.labelling.fleet import DEFAULT_HOP, summarise_track
    from mavclass.telemetry.fastpath import windows_from_batch
    from mavclass.training.sources import window_groups

    names = classifier.class_names
    rows = []
    for c, batch in enumerate(batches):
        wb = windows_from_batch(batch, telemetry_rate, telemetry_rate, loss, rng=rng, seconds=classifier.window_seconds,
                                rate=classifier.rate, hop=classifier.window_seconds * DEFAULT_HOP,
                                telemetry_world=telemetry_world)
        if not len(wb):
            continue
        result = classifier.classify(wb)
        flight = window_groups(wb, len(batch), 0)
        for f in np.unique(flight):
            idx = np.flatnonzero(flight == f)
            windows, results = wb.subset(idx), result.subset(idx)
            summary, _, _ = summarise_track("", (int(f), 1), None, windows, results, names,
                                            gamma=classifier.gamma, calibration=classifier.calibration)
            rows.append({"class": names[c], "flight": int(f), "windows": int(len(idx)),
                         "label_verdict": summary["label"], "confidence_verdict": summary["confidence"],
                         "informative": summary["informative"], "manoeuvring": summary["manoeuvring"]})
    return pd.DataFrame(rows)


def flight_accuracy(flights: pd.DataFrame, config: VerdictConfig = DEFAULT_CONFIG) -> pd.DataFrame:
    """Share of flights labelled right per true class (and in all), for each label column: exactly, and at
    the coarse level (``rotorcraft`` right for either rotorcraft class)."""
    votes = [c[len("label_"):] for c in flights.columns if c.startswith("label_")]
    right = pd.DataFrame({v: flights[f"label_{v}"] == flights["class"] for v in votes})
    for v in votes:
        right[f"{v}_coarse"] = [coarse(str(a), config) == coarse(str(b), config)
                                for a, b in zip(flights[f"label_{v}"], flights["class"], strict=True)]
    cols = [c for c in right.columns]
    right["class"] = flights["class"]
    table = right.groupby("class", sort=False)[cols].mean()
    table.loc["all"] = right[cols].mean()
    table["flights"] = [*flights.groupby("class", sort=False).size(), len(flights)]
    return table


def confident_flights(flights: pd.DataFrame, threshold: float) -> pd.DataFrame:
    """Per label column: share of flights whose verdict has confidence >= ``threshold``, and the accuracy of those.

    The MISMATCH flag trusts a verdict only from this confidence on, so this says how often
    it can speak up over a whole log, and how often it would then be right.
    """
    rows = []
    for vote in [c[len("label_"):] for c in flights.columns if c.startswith("label_")]:
        sure = flights[f"confidence_{vote}"].to_numpy(float) >= threshold
        right = np.array([coarse(str(a)) == coarse(str(b)) and (a not in DEFAULT_CONFIG.rotorcraft or a == b)
                          for a, b in zip(flights[f"label_{vote}"], flights["class"], strict=True)], dtype=bool)
        rows.append({"vote": vote, "threshold": threshold, "share_confident": float(sure.mean()) if len(sure) else np.nan,
                     "accuracy_confident": float(right[sure].mean()) if sure.any() else np.nan,
                     "confident_flights": int(sure.sum())})
    return pd.DataFrame(rows)


def flight_calibration(flights: pd.DataFrame) -> dict:
    """Reliability of whole-flight verdicts: confidence against right (``rotorcraft`` right at the coarse level)."""
    right = np.array([coarse(str(a)) == coarse(str(b)) and (a not in DEFAULT_CONFIG.rotorcraft or a == b)
                      for a, b in zip(flights["label_verdict"], flights["class"], strict=True)], dtype=bool)
    return reliability(flights["confidence_verdict"].to_numpy(float), right)


def evaluate(classifier: Classifier, lw: LabelledWindows) -> tuple[dict, Classification]:
    """Classify ``lw`` and summarise it (with the verdict scores under the model's calibration)."""
    result = classifier.classify(lw.windows)
    return summarise(result, lw, classifier.gamma, classifier.calibration), result


def noise_table(classifier: Classifier, lw: LabelledWindows, seed: int,
                levels: tuple[tuple[float, float], ...] = PAPER_LEVELS) -> pd.DataFrame:
    """The paper's Table V: accuracies at each (state, derivative) noise level."""
    stds = component_std(lw.windows)
    rows = []
    for k, (sx, sd) in enumerate(levels):
        noisy = add_paper_noise(lw.windows, sx, sd, np.random.default_rng(seed + 1000 + k), stds)
        s = summarise(classifier.classify(noisy), LabelledWindows(noisy, lw.labels, lw.groups, lw.class_names))
        rep = s["report_paper_style"]
        row = {"noise_states": sx, "noise_derivatives": sd, "accuracy_paper_style": s["accuracy_paper_style"],
               "accuracy_informative": s["accuracy_informative"], "ambiguous_share": s["ambiguous_share"]}
        for name in lw.class_names:
            row[f"recall_{name}"] = float(rep.loc[name, "recall"])
        rows.append(row)
    return pd.DataFrame(rows)
