"""The verdict layer: the one place where window results become what the tool tells a user.

Every window and every vehicle gets exactly one verdict (``listen``, ``label``,
``evaluate`` and the Python API all call this module):

- a class name (``quadcopter`` = any multirotor, ``fixed-wing``, ``helicopter``)
  when the calibrated probability of that class is at least ``confident``,
  or when fixed-wing is the best fit (fixed-wing has no sibling to split with);
- ``rotorcraft``: fixed-wing is not the best fit, but the data do not resolve
  quadcopter against helicopter (in the paper's models their vertical
  flight is identical); its confidence is the two rotorcraft together;
- ``ambiguous``: the window carries no motion, every class fits;
- ``invalid`` with a named reason (:mod:`mavclass.verdicts.validity`): not flight data;
- ``unfamiliar``: the best class fits worse than it ever did on held-out
  simulated windows of that class (:mod:`mavclass.verdicts.calibration`): none of the
  models explains the data;
- for a vehicle only, ``vtol``: confident fixed-wing and confident rotorcraft
  phases in the same flight.

Only a class or ``rotorcraft`` is evidence. Only a confident class verdict
raises MISMATCH against a declared class, and ``rotorcraft`` against a
declared fixed-wing (the coarse level).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mavclass.verdicts.calibration import Calibration, flight_probabilities, window_probabilities
from mavclass.verdicts.evidence import AMBIGUOUS, Evidence
from mavclass.verdicts.trim_evidence import (
    TrimEvidence,
    TrimFit,
    helicopter_share,
    split_rotorcraft,
)

ROTORCRAFT = "rotorcraft"
INVALID = "invalid"
UNFAMILIAR = "unfamiliar"
VTOL = "vtol"
NOT_AIRCRAFT = "not an aircraft"


@dataclass(frozen=True)
class VerdictConfig:
    """The rules' few numbers. ``confident``: a class verdict on a rotorcraft, and MISMATCH, need it."""

    confident: float = 0.9
    rotorcraft: tuple[str, ...] = ("quadcopter", "helicopter")  # classes that make up ``rotorcraft``
    vtol_min_windows: int = 3  # confident windows of each phase before a vehicle is called a VTOL
    vtol_min_share: float = 0.15  # ... and each phase's share of the evidence windows
    coarse_agreement: float = 0.9  # share of a mostly unfamiliar vehicle's windows that must agree on the kind
    coarse_min_windows: int = 3  # ... and at least this many of them


DEFAULT_CONFIG = VerdictConfig()


def decide(probabilities: dict[str, float], config: VerdictConfig = DEFAULT_CONFIG) -> tuple[str, float]:
    """(verdict, its confidence) from calibrated class probabilities: a class, or ``rotorcraft``."""
    if not probabilities:
        return AMBIGUOUS, math.nan
    best = max(probabilities, key=lambda c: probabilities[c])
    p_best = float(probabilities[best])
    if best not in config.rotorcraft:
        return best, p_best
    if p_best >= config.confident:
        return best, p_best
    return ROTORCRAFT, float(sum(probabilities.get(c, 0.0) for c in config.rotorcraft))


def is_mismatch(declared_class: str | None, verdict: str | None, confidence: float | None,
                class_names: Sequence[str], config: VerdictConfig = DEFAULT_CONFIG) -> bool:
    """True when a confident verdict contradicts the declared class.

    Nothing to contradict for an undeclared, generic or VTOL vehicle; nothing contradicts it but a
    class verdict, or ``rotorcraft`` against a declared fixed-wing, at >= ``confident``.
    """
    if declared_class not in class_names or verdict is None or declared_class == verdict:
        return False
    if confidence is None or not math.isfinite(confidence) or confidence < config.confident:
        return False
    if verdict in class_names:
        return True
    return verdict == ROTORCRAFT and declared_class not in config.rotorcraft


def is_confident_error(verdict: str | None, confidence: float | None, true_class: str,
                       config: VerdictConfig = DEFAULT_CONFIG) -> bool:
    """True when a verdict says something false at >= ``confident`` (docs/verdicts.md, "Confident errors").

    The one definition ``label --truth`` and ``evaluate`` count: a class other than the true class, or
    ``rotorcraft`` when the true class is not a rotorcraft class (a fixed-wing, or not an aircraft).
    ``ambiguous``, ``invalid`` and ``unfamiliar`` claim nothing, and nothing is false of a true VTOL
    (``vtol``): it flies as a fixed-wing and as a rotorcraft (only ``vtol`` is right for it, though).
    """
    if verdict is None or confidence is None or not math.isfinite(confidence) or confidence < config.confident:
        return False
    if true_class == VTOL:
        return False
    if verdict == ROTORCRAFT:
        return true_class not in config.rotorcraft
    if verdict in (AMBIGUOUS, INVALID, UNFAMILIAR, VTOL, NOT_AIRCRAFT):
        return False
    return verdict != true_class


@dataclass
class WindowVerdicts:
    """One verdict per window, aligned with the WindowBatch it came from."""

    labels: list[str]
    confidences: np.ndarray  # (W,) of the verdict (nan for invalid / ambiguous)
    probabilities: np.ndarray  # (W, C) calibrated; uniform where the data cannot favour a class
    reasons: list[str]  # why a window is not a class ("" when it is)
    losses: np.ndarray  # (W, C) raw losses
    coarse: list[str] = field(default_factory=list)  # an unfamiliar window's clear coarse answer, else ""

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def evidence(self) -> np.ndarray:
        """(W,) bool: the window counts towards the vehicle's verdict (a class or ``rotorcraft``)."""
        return np.array([lab not in (AMBIGUOUS, INVALID, UNFAMILIAR) for lab in self.labels], dtype=bool)


def judge_windows(losses: np.ndarray, informative: np.ndarray, gate: Sequence[str], class_names: Sequence[str],
                  gamma: float, calibration: Calibration | None = None,
                  config: VerdictConfig = DEFAULT_CONFIG, wing_reasons: Sequence[str] | None = None) -> WindowVerdicts:
    """Window verdicts from per-class losses (W, C), data-based informativeness and gate reasons.

    ``wing_reasons`` (:func:`mavclass.telemetry.motion.not_wing_borne`): a window the fixed-wing fits
    best but flown in a way no wing flies (nose down below its path, tail first, beyond stall) is
    a rotorcraft at speed, so it is ``unfamiliar``, never fixed-wing evidence."""
    cal = calibration or Calibration()
    losses = np.asarray(losses, dtype=float).reshape(-1, len(class_names))
    n, n_cls = losses.shape
    informative = np.asarray(informative, dtype=bool).reshape(n)
    probs = window_probabilities(losses, gamma, cal, class_names) if n else np.zeros((0, n_cls))
    labels, reasons = [], []
    coarse = [""] * n
    conf = np.full(n, math.nan)
    for w in range(n):
        row = losses[w]
        if gate[w]:
            labels.append(INVALID)
            reasons.append(gate[w])
            probs[w] = 1.0 / n_cls
        elif not np.isfinite(row).all():
            labels.append(AMBIGUOUS)
            reasons.append("no valid samples in the window")
            probs[w] = 1.0 / n_cls
        elif not informative[w]:
            labels.append(AMBIGUOUS)
            reasons.append("no dynamics to judge: parked or perfectly still (every class fits)")
            probs[w] = 1.0 / n_cls
        else:
            best = int(np.argmin(row))
            limit = cal.residual_limit.get(class_names[best])
            if limit is not None and row[best] > limit and not _sibling_fits(row, best, class_names, cal, config):
                labels.append(UNFAMILIAR)
                why = (f"best fit {class_names[best]} at loss {row[best]:.3g}, beyond the "
                       f"{limit:.3g} seen on held-out {class_names[best]} calibration windows")
                group, ratio = coarse_answer(row, class_names, config)
                if cal.coarse_ratio > 0 and ratio >= cal.coarse_ratio:
                    coarse[w] = group
                    why += f"; the coarse answer is clear: {group} (the other kind fits {ratio:.1f}x worse)"
                reasons.append(why)
                continue
            verdict, c = decide(dict(zip(class_names, probs[w], strict=True)), config)
            wing = wing_reasons[w] if wing_reasons is not None else ""
            if verdict not in (*config.rotorcraft, ROTORCRAFT) and wing:
                labels.append(UNFAMILIAR)
                reasons.append(f"fits {verdict} best but {wing}: not wing-borne (a rotorcraft at speed)")
                continue
            why = ""
            smooth = cal.clean_limit.get(class_names[best])
            if smooth is not None and row[best] > smooth and not _sibling_fits(row, best, class_names, cal, config,
                                                                                 cal.clean_limit):
                probs[w] = _tempered(probs[w], class_names, config)
                verdict, c = decide(dict(zip(class_names, probs[w], strict=True)), config)
                why = (f"fits {class_names[best]} best at loss {row[best]:.3g} only as a shaking airframe does "
                       f"(smooth flight stays within {smooth:.3g}): not confident alone")
            labels.append(verdict)
            conf[w] = c
            reasons.append(why)
    return WindowVerdicts(labels, conf, probs, reasons, losses, coarse)


SHAKY_CEILING = 0.89  # a window fitted only as a shaking airframe is never confident alone


def _tempered(p: np.ndarray, class_names: Sequence[str], config: VerdictConfig) -> np.ndarray:
    """``p`` mixed with the uniform distribution just enough that its verdict's confidence is at most
    :data:`SHAKY_CEILING` (the order of the classes is kept). That confidence is the mass of the
    verdict's classes (the best one; the rotorcraft group for a rotorcraft, as no member reaches the
    confident threshold once the group is below it), linear in the mixing weight a:
    a m + (1 - a) k / n, solved for the ceiling."""
    best = class_names[int(np.argmax(p))]
    members = [c in config.rotorcraft if best in config.rotorcraft else c == best for c in class_names]
    mass = float(np.sum(p[members]))
    if mass <= SHAKY_CEILING:
        return p
    floor = sum(members) / len(p)
    a = (SHAKY_CEILING - floor) / (mass - floor) * (1.0 - 1e-12)
    return a * p + (1.0 - a) / len(p)


def _sibling_fits(row: np.ndarray, best: int, class_names: Sequence[str], cal: Calibration,
                  config: VerdictConfig, limits: dict[str, float] | None = None) -> bool:
    """True when another class of the best class's group (quadcopter beside helicopter) fits within
    its own residual limit (``limits``, default the calibration's): the window's dynamics are familiar
    as that kind, whichever sibling the losses favour (the split between them is the least certain
    part of the model)."""
    if class_names[best] not in config.rotorcraft:
        return False
    for i, name in enumerate(class_names):
        limit = (cal.residual_limit if limits is None else limits).get(name)
        if i != best and name in config.rotorcraft and limit is not None and row[i] <= limit:
            return True
    return False


def coarse_answer(row: np.ndarray, class_names: Sequence[str], config: VerdictConfig = DEFAULT_CONFIG
                  ) -> tuple[str, float]:
    """The coarse group a window's losses favour (``rotorcraft``, or a class outside it) and how many
    times worse the best class of the other side fits (inf when one side has no class)."""
    rot = [i for i, c in enumerate(class_names) if c in config.rotorcraft]
    other = [i for i in range(len(class_names)) if i not in rot]
    best = int(np.argmin(row))
    mine, theirs = (rot, other) if best in rot else (other, rot)
    group = ROTORCRAFT if best in rot and len(rot) > 1 else class_names[best]
    if not theirs:
        return group, math.inf
    return group, float(np.min(row[theirs]) / max(float(np.min(row[mine])), 1e-12))


@dataclass
class VehicleEvidence(Evidence):
    """A vehicle's evidence (live "since seen", or a whole log): the loss sums of its evidence windows
    (see :class:`mavclass.verdicts.evidence.Evidence`), plus how many windows got each verdict, the named
    reasons of its invalid windows, and its confident phases (fixed-wing / rotorcraft) for VTOLs."""

    counts: Counter = field(default_factory=Counter)
    invalid_reasons: Counter = field(default_factory=Counter)
    phases: Counter = field(default_factory=Counter)
    trim: TrimEvidence = field(default_factory=TrimEvidence)
    unfamiliar_coarse: Counter = field(default_factory=Counter)  # unfamiliar windows' clear coarse answers

    def add_window(self, verdict: str, confidence: float, losses: np.ndarray, reason: str = "",
                   t_end: float | None = None, seconds: float | None = None, manoeuvring: bool = False,
                   config: VerdictConfig = DEFAULT_CONFIG, trim=None, trim_index: int = 0,
                   coarse: str = "") -> None:
        """Count one judged window (bounded: counters keyed by a few verdicts and reason names).
        ``trim``: the window's :class:`~mavclass.telemetry.trim.TrimRows` (row ``trim_index``), pooled
        for an evidence window with the share of its data not counted before."""
        self.counts[verdict] += 1
        if verdict == INVALID:
            from mavclass.verdicts.validity import reason_code

            self.invalid_reasons[reason_code(reason)] += 1
            return
        if verdict == UNFAMILIAR and coarse:
            self.unfamiliar_coarse[coarse] += 1
        if verdict in (AMBIGUOUS, UNFAMILIAR):
            return
        before = self.covered
        if not self.add(losses, t_end, seconds, manoeuvring):
            return
        if trim is not None:
            self.trim.add(trim, trim_index, self.covered - before, t_end)
        if confidence is not None and math.isfinite(confidence) and confidence >= config.confident:
            self.phases[ROTORCRAFT if verdict in (*config.rotorcraft, ROTORCRAFT) else verdict] += 1

    @property
    def judged(self) -> int:
        return int(sum(self.counts.values()))


@dataclass
class VehicleVerdict:
    """What the tool says about one vehicle over all its windows."""

    label: str | None  # a verdict, or None before the first window
    confidence: float  # nan when the verdict is not a class / rotorcraft
    probabilities: dict[str, float]
    reason: str
    mismatch: bool
    counts: dict[str, int]
    phases: dict[str, int]
    evidence_windows: int
    manoeuvring: int
    trim: TrimFit | None = None  # the flight's body-fixed roll trim fit (tail-rotor evidence), if any


def judge_vehicle(ev: VehicleEvidence, class_names: Sequence[str], gamma: float,
                  calibration: Calibration | None = None, declared_class: str | None = None,
                  config: VerdictConfig = DEFAULT_CONFIG) -> VehicleVerdict:
    """The vehicle's verdict: the paper's argmin rule over its evidence windows, calibrated, or why not."""
    cal = calibration or Calibration()
    counts = dict(ev.counts)
    phases = dict(ev.phases)

    fit = ev.trim.fit(cal.trim_se_scale or 1.0)  # reported as fitted; used only once calibrated

    def out(label, confidence=math.nan, probs=None, reason="", mismatch=False):
        return VehicleVerdict(label, confidence, probs or {}, reason, mismatch, counts, phases, ev.windows,
                              ev.manoeuvring, fit)

    if not ev.judged:
        return out(None)
    unfamiliar = counts.get(UNFAMILIAR, 0)
    if ev.windows == 0 and unfamiliar == 0:
        if counts.get(AMBIGUOUS, 0):
            return out(AMBIGUOUS, reason="no motion to judge in any valid window")
        top, k = ev.invalid_reasons.most_common(1)[0] if ev.invalid_reasons else ("not flight data", 0)
        return out(INVALID, reason=f"{top} ({k} of {ev.judged} windows)")
    if unfamiliar > ev.windows:
        said = _coarse_despite_unfamiliar(ev, unfamiliar, config)
        if said is not None:
            return out(said[0], reason=said[1])
        return out(UNFAMILIAR, reason=f"{unfamiliar} of {unfamiliar + ev.windows} judged windows fit no class "
                                      "as well as simulated flights of that class do")
    fw = [c for c in class_names if c not in config.rotorcraft]
    k_rot = phases.get(ROTORCRAFT, 0)
    k_fw = sum(phases.get(c, 0) for c in fw)
    if min(k_rot, k_fw) >= config.vtol_min_windows and min(k_rot, k_fw) >= config.vtol_min_share * ev.windows:
        return out(VTOL, reason=f"confident fixed-wing ({k_fw}) and rotorcraft ({k_rot}) phases")
    p = flight_probabilities(ev.sums / ev.windows, ev.covered, gamma, cal, class_names)
    probs = {c: float(v) for c, v in zip(class_names, p, strict=True)}
    if cal.trim_se_scale > 0 and len(config.rotorcraft) == 2:  # the tail rotor's evidence, when calibrated
        probs = split_rotorcraft(probs, helicopter_share(fit, cal.trim_wind_fraction), *config.rotorcraft)
    label, confidence = decide(probs, config)
    mismatch = is_mismatch(declared_class, label, confidence, class_names, config)
    rotary = label in (*config.rotorcraft, ROTORCRAFT)
    other = k_fw if rotary else k_rot  # confident windows of the kind the verdict is not
    reason = ""
    if other:
        reason = (f"also {other} confident {'fixed-wing' if rotary else ROTORCRAFT} window(s), too few for vtol "
                  f"(at least {config.vtol_min_windows} and {config.vtol_min_share:.0%} of the evidence)")
        declared_other = declared_class in fw if rotary else declared_class in config.rotorcraft
        if mismatch and declared_other and other >= config.vtol_min_windows:
            mismatch = False  # the declared kind flew a phase of its own: a VTOL's, not a spoof's
            reason += "; no MISMATCH, as the declared kind flew a confident phase"
    return out(label, confidence, probs, reason, mismatch)


def _coarse_despite_unfamiliar(ev: VehicleEvidence, unfamiliar: int,
                               config: VerdictConfig) -> tuple[str, str] | None:
    """(verdict, reason) when a mostly unfamiliar vehicle's windows still agree on the coarse kind
    (docs/verdicts.md: the dynamics are unfamiliar, the kind is not); None otherwise. Its confidence
    is not a calibrated probability, so it never raises MISMATCH."""
    if not ev.unfamiliar_coarse:
        return None
    group, k = ev.unfamiliar_coarse.most_common(1)[0]
    if k < config.coarse_min_windows or k < config.coarse_agreement * unfamiliar:
        return None
    if any(c != group for c in ev.phases):  # a confident phase of the other kind: not one clear answer
        return None
    return group, (f"dynamics unfamiliar in {unfamiliar} of {unfamiliar + ev.windows} judged windows (beyond the "
                   f"residuals of held-out calibration flights), but {k} of them fit {group} far better than the other "
                   "kind; not calibrated as a probability, so no MISMATCH")


def judge_log(verdicts: WindowVerdicts, t_start: np.ndarray, seconds: float, manoeuvring: np.ndarray,
              class_names: Sequence[str], gamma: float, calibration: Calibration | None = None,
              declared_class: str | None = None, config: VerdictConfig = DEFAULT_CONFIG,
              trim=None) -> tuple[VehicleVerdict, VehicleEvidence]:
    """A whole log's verdict for one vehicle: its windows fed in time order to the same evidence as live
    (``trim``: the windows' :class:`~mavclass.telemetry.trim.TrimRows`, aligned with them)."""
    ev = VehicleEvidence(len(class_names))
    order = np.argsort(np.asarray(t_start, dtype=float), kind="stable")
    for i in order:
        ev.add_window(verdicts.labels[i], float(verdicts.confidences[i]), verdicts.losses[i], verdicts.reasons[i],
                      float(t_start[i]) + seconds, seconds, bool(manoeuvring[i]), config, trim, int(i),
                      verdicts.coarse[i] if verdicts.coarse else "")
    return judge_vehicle(ev, class_names, gamma, calibration, declared_class, config), ev
