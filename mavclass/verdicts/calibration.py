"""Confidence calibration: what the model file says its losses are worth, fitted on held-out simulated flights.

A window's raw confidence softmax(-gamma L) is not a probability: on real
vehicles it ran to 1.00 for wrong labels. Over a flight, windows are
correlated, so treating each window's worth of data as independent evidence
made 30 look-alike windows reach 1.00. The calibration stores four things,
each fitted on simulated flights the model never saw (``mavclass calibrate``):

- ``window_temperature`` T: window probabilities are softmax(-gamma L / T)
  (temperature scaling, fitted by log-likelihood);
- ``flight_exponent`` a: over a flight, the mean loss of its evidence windows
  is scaled by n^a instead of n (n = data covered, in window lengths); a = 1
  is full independence, a = 0 one window's worth (fitted by log-likelihood);
- ``floor`` e: every probability is mixed with e of the uniform one, since
  a finite set of held-out flights cannot vouch for an error rate below about
  1 / (flights + 1);
- ``residual_limit`` per class: the largest best-class loss seen on held-out
  informative windows of that class (its 99.9th percentile); a window whose
  best class fits worse than that class ever did is ``unfamiliar``;
- ``split_classes`` with ``split_temperature`` and ``split_exponent``: the
  split inside a group of sibling classes (quadcopter against helicopter) is
  far less certain than the coarse one (fixed-wing against rotorcraft), and one
  temperature for both made resolved rotorcraft labels overconfident; the
  group's share comes from the coarse softmax, the split within it from its own
  temperature and exponent, fitted on the group's windows and flights alone.

Pure numpy/scipy: the verdict layer uses it without torch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

RESIDUAL_QUANTILE = 0.999


@dataclass
class Calibration:
    """Fitted calibration (identity when a model file has none: T = 1, a = 1, no floor, no limits)."""

    window_temperature: float = 1.0
    flight_exponent: float = 1.0
    floor: float = 0.0
    residual_limit: dict[str, float] = field(default_factory=dict)
    split_classes: list[str] = field(default_factory=list)
    split_temperature: float = 1.0
    split_exponent: float = 1.0
    fitted_on: dict = field(default_factory=dict)  # seeds, flights, windows, rates: how it was made
    # scale on the roll-trim fit's standard error (mavclass.verdicts.trim_evidence); 0: the trim is
    # not used (a calibration made before it was fitted)
    trim_se_scale: float = 0.0
    # an unfamiliar window whose other kind (fixed-wing against rotorcraft) fits this many times worse
    # still says which kind it is (mavclass.verdicts.verdict.coarse_answer); 0: off
    coarse_ratio: float = 0.0
    # share of the fitted wind lean added to the trim fit's model error (trim_evidence.helicopter_share)
    trim_wind_fraction: float = 0.0
    # per class, the residual limit of smooth flight (simulated and SITL, without the autopilot world's
    # airframe wobble): a window fitted only beyond it, within ``residual_limit``, is judged but cannot
    # be confident alone (mavclass.verdicts.verdict.judge_windows); empty: no such windows
    clean_limit: dict[str, float] = field(default_factory=dict)

    @property
    def fitted(self) -> bool:
        return bool(self.fitted_on)

    def summary(self) -> str:
        """A few lines saying what the calibration does, for ``mavclass calibrate`` (the model file keeps
        the full record, ``to_dict``)."""
        fit = self.fitted_on
        scalars = {k: v for k, v in fit.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
        lines = [f"window temperature {self.window_temperature:.3g} (probabilities from softmax(-gamma L / T))",
                 f"flight exponent {self.flight_exponent:.3g} (a flight's loss scaled by n^a: its windows are "
                 "correlated)",
                 f"probability floor {self.floor:.3g} (held-out flights cannot vouch for less)"]
        if self.split_classes:
            lines.append(f"{' / '.join(self.split_classes)} split: temperature {self.split_temperature:.3g}, "
                         f"flight exponent {self.split_exponent:.3g}")
        if self.residual_limit:
            limits = ", ".join(f"{c} {v:.3g}" for c, v in self.residual_limit.items())
            lines.append(f"residual limits (beyond them a window is unfamiliar): {limits}")
        if self.clean_limit:
            limits = ", ".join(f"{c} {v:.3g}" for c, v in self.clean_limit.items())
            lines.append(f"smooth-flight limits (beyond them a window is never confident alone): {limits}")
        if self.trim_se_scale:
            lines.append(f"roll-trim standard-error scale {self.trim_se_scale:.3g}, wind fraction "
                         f"{self.trim_wind_fraction:.3g} (the tail rotor's evidence over whole flights)")
        if self.coarse_ratio:
            lines.append(f"coarse ratio {self.coarse_ratio:.3g} (an unfamiliar window still says its kind)")
        if scalars:
            lines.append("fitted on: " + ", ".join(f"{k} {v}" for k, v in scalars.items()))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, doc: dict | None) -> Calibration:
        """From a model file's metadata; raises ValueError on values that make no sense."""
        if not doc:
            return cls()
        cal = cls(float(doc.get("window_temperature", 1.0)), float(doc.get("flight_exponent", 1.0)),
                  float(doc.get("floor", 0.0)),
                  {str(k): float(v) for k, v in dict(doc.get("residual_limit", {})).items()},
                  [str(c) for c in doc.get("split_classes", [])], float(doc.get("split_temperature", 1.0)),
                  float(doc.get("split_exponent", 1.0)), dict(doc.get("fitted_on", {})),
                  float(doc.get("trim_se_scale", 0.0)), float(doc.get("coarse_ratio", 0.0)),
                  float(doc.get("trim_wind_fraction", 0.0)),
                  {str(k): float(v) for k, v in dict(doc.get("clean_limit", {})).items()})
        if not (math.isfinite(cal.window_temperature) and cal.window_temperature > 0):
            raise ValueError(f"window_temperature must be positive, got {cal.window_temperature}")
        if not (0.0 <= cal.flight_exponent <= 1.0):
            raise ValueError(f"flight_exponent must lie in [0, 1], got {cal.flight_exponent}")
        if not (0.0 <= cal.floor < 0.5):
            raise ValueError(f"floor must lie in [0, 0.5), got {cal.floor}")
        if not (math.isfinite(cal.split_temperature) and cal.split_temperature > 0):
            raise ValueError(f"split_temperature must be positive, got {cal.split_temperature}")
        if not (0.0 <= cal.split_exponent <= 1.0):
            raise ValueError(f"split_exponent must lie in [0, 1], got {cal.split_exponent}")
        if not (math.isfinite(cal.trim_se_scale) and 0.0 <= cal.trim_se_scale <= 100.0):
            raise ValueError(f"trim_se_scale must lie in [0, 100], got {cal.trim_se_scale}")
        if not (math.isfinite(cal.trim_wind_fraction) and 0.0 <= cal.trim_wind_fraction <= 5.0):
            raise ValueError(f"trim_wind_fraction must lie in [0, 5], got {cal.trim_wind_fraction}")
        if not (math.isfinite(cal.coarse_ratio) and cal.coarse_ratio >= 0.0):
            raise ValueError(f"coarse_ratio must be finite and >= 0, got {cal.coarse_ratio}")
        if any(not (math.isfinite(v) and v > 0) for v in (*cal.residual_limit.values(), *cal.clean_limit.values())):
            raise ValueError("residual limits must be positive and finite")
        return cal


def softmax_losses(losses: np.ndarray, scale: np.ndarray | float, floor: float = 0.0) -> np.ndarray:
    """Probabilities softmax(-scale * L) over the last axis (rows of non-finite losses: uniform), floored."""
    losses = np.asarray(losses, dtype=float)
    scale = np.asarray(scale, dtype=float)
    finite = np.isfinite(losses).all(-1, keepdims=True)
    safe = np.where(finite, losses, 0.0)
    logits = -(scale[..., None] if scale.ndim else scale) * (safe - safe.min(-1, keepdims=True))
    p = np.exp(logits)
    p /= p.sum(-1, keepdims=True)
    p = np.where(finite, p, 1.0 / losses.shape[-1])
    return (1.0 - floor) * p + floor / losses.shape[-1]


def _split_index(cal: Calibration, class_names) -> list[int]:
    if class_names is None or len(cal.split_classes) < 2:
        return []
    idx = [list(class_names).index(c) for c in cal.split_classes if c in class_names]
    return idx if len(idx) >= 2 else []


def _probabilities(losses: np.ndarray, coarse_scale, split_scale, cal: Calibration, class_names) -> np.ndarray:
    p = softmax_losses(losses, coarse_scale)
    idx = _split_index(cal, class_names)
    if idx:
        group = p[..., idx].sum(-1, keepdims=True)
        p[..., idx] = group * softmax_losses(np.asarray(losses, dtype=float)[..., idx], split_scale)
    n = p.shape[-1]
    return (1.0 - cal.floor) * p + cal.floor / n


def window_probabilities(losses: np.ndarray, gamma: float, cal: Calibration, class_names=None) -> np.ndarray:
    """Calibrated per-window probabilities (W, C); ``class_names`` places the split group."""
    return _probabilities(losses, gamma / cal.window_temperature, gamma / cal.split_temperature, cal, class_names)


def flight_probabilities(mean_losses: np.ndarray, covered: float, gamma: float, cal: Calibration,
                         class_names=None) -> np.ndarray:
    """Calibrated probabilities of a whole flight from its evidence windows' mean losses and coverage."""
    n = max(float(covered), 1.0)
    return _probabilities(np.asarray(mean_losses, dtype=float)[None], gamma / cal.window_temperature * n**cal.flight_exponent,
                          gamma / cal.split_temperature * n**cal.split_exponent, cal, class_names)[0]


def _nll(losses: np.ndarray, truth: np.ndarray, scale: np.ndarray) -> float:
    p = softmax_losses(losses, scale)
    return float(-np.mean(np.log(np.clip(p[np.arange(len(truth)), truth], 1e-12, None))))


def fit_temperature(losses: np.ndarray, truth: np.ndarray, gamma: float) -> float:
    """T minimising the log-loss of softmax(-gamma L / T) on labelled windows."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda lt: _nll(losses, truth, np.full(len(truth), gamma / math.exp(lt))),
                          bounds=(math.log(1e-2), math.log(1e3)), method="bounded")
    return float(math.exp(res.x))


CONFIDENT = 0.9  # the level at which a verdict may raise MISMATCH (mavclass.verdicts.verdict)
MIN_CONFIDENT_ACCURACY = 0.97  # held-out flights labelled at >= CONFIDENT must be right this often


def fit_flight_exponent(mean_losses: np.ndarray, covered: np.ndarray, truth: np.ndarray, gamma: float,
                        temperature: float, confident: float = CONFIDENT,
                        min_accuracy: float = MIN_CONFIDENT_ACCURACY) -> float:
    """a in [0, 1] with the best log-loss of flights' softmax(-gamma / T * n^a * mean L) among those whose
    held-out flights labelled at >= ``confident`` are right at least ``min_accuracy`` of the time.

    Log-likelihood alone is dominated by the many near-even flights and let a few confidently wrong
    ones through; the constraint is the conformal half of the fit, with the share right estimated by
    Laplace's rule (k confident flights all right vouch for (k + 1) / (k + 2)); a = 0, one window's
    worth, is the fallback when no exponent meets it.
    """
    n = np.maximum(np.asarray(covered, dtype=float), 1.0)
    truth = np.asarray(truth)
    best_a, best_nll = 0.0, math.inf
    for a in np.linspace(0.0, 1.0, 51):
        scale = gamma / temperature * n**a
        p = softmax_losses(mean_losses, scale)
        sure = p.max(1) >= confident
        right, k = int((p.argmax(1)[sure] == truth[sure]).sum()), int(sure.sum())
        if k and (right + 1) / (k + 2) < min_accuracy:  # Laplace's rule: a few lucky flights vouch for little
            continue
        nll = _nll(mean_losses, truth, scale)
        if nll < best_nll:
            best_a, best_nll = float(a), nll
    return best_a


def residual_limits(losses: np.ndarray, truth: np.ndarray, class_names: Sequence[str],
                    quantile: float = RESIDUAL_QUANTILE) -> dict[str, float]:
    """Per class: the ``quantile`` of its own loss over held-out informative windows of that class."""
    out = {}
    for c, name in enumerate(class_names):
        own = np.asarray(losses, dtype=float)[np.asarray(truth) == c, c]
        own = own[np.isfinite(own)]
        if len(own):
            out[name] = float(max(np.quantile(own, quantile), 1e-9))
    return out


COARSE_MARGIN = 1.5  # the coarse ratio is this far beyond the largest by which a wrong kind ever won
COARSE_FLOOR = 3.0  # ... and never below this (a finite set of windows vouches for little)


def fit_coarse_ratio(losses: np.ndarray, truth: np.ndarray, class_names: Sequence[str],
                     rotorcraft: Sequence[str], margin: float = COARSE_MARGIN, floor: float = COARSE_FLOOR) -> float:
    """The loss ratio (other kind's best over the winner's) beyond which a window's coarse answer is
    clear: ``margin`` times the largest ratio by which the wrong kind (fixed-wing against
    rotorcraft) won on held-out labelled windows, at least ``floor``."""
    losses = np.asarray(losses, dtype=float)
    truth = np.asarray(truth)
    rot = np.array([c in rotorcraft for c in class_names])
    if rot.all() or not rot.any() or not len(losses):
        return 0.0
    best_rot = np.min(losses[:, rot], axis=1)
    best_other = np.min(losses[:, ~rot], axis=1)
    says_rot = best_rot <= best_other
    is_rot = rot[truth]
    ratio = np.where(says_rot, best_other / np.maximum(best_rot, 1e-12), best_rot / np.maximum(best_other, 1e-12))
    wrong = (says_rot != is_rot) & np.isfinite(ratio)
    worst = float(ratio[wrong].max()) if wrong.any() else 1.0
    return float(max(margin * worst, floor))


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = 10) -> dict:
    """Reliability table and expected calibration error of (confidence, correct) pairs."""
    confidence = np.asarray(confidence, dtype=float)
    correct = np.asarray(correct, dtype=bool)
    keep = np.isfinite(confidence)
    confidence, correct = confidence[keep], correct[keep]
    edges = np.linspace(0.0, 1.0, bins + 1)
    rows, ece = [], 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (confidence >= lo) & ((confidence < hi) | (hi == 1.0))
        if sel.any():
            acc, conf = float(correct[sel].mean()), float(confidence[sel].mean())
            ece += sel.sum() / max(len(confidence), 1) * abs(acc - conf)
            rows.append({"lo": float(lo), "hi": float(hi), "count": int(sel.sum()), "accuracy": acc,
                         "confidence": conf})
    sure = confidence >= 0.9
    return {"expected_calibration_error": float(ece) if len(confidence) else float("nan"), "bins": rows,
            "count": int(len(confidence)), "share_at_0_9": float(sure.mean()) if len(confidence) else float("nan"),
            "accuracy_at_0_9": float(correct[sure].mean()) if sure.any() else float("nan")}
