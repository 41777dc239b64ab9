"""The verdict layer (mavclass.verdicts.verdict): window verdicts, vehicle verdicts, the one MISMATCH rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavclass.verdicts.calibration import Calibration
from mavclass.verdicts.evidence import AMBIGUOUS
from mavclass.verdicts.verdict import (
    DEFAULT_CONFIG,
    INVALID,
    ROTORCRAFT,
    UNFAMILIAR,
    VTOL,
    VehicleEvidence,
    VerdictConfig,
    decide,
    is_mismatch,
    judge_log,
    judge_vehicle,
    judge_windows,
)

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
GAMMA = 10.0
QUAD = np.array([0.0, 0.8, 0.8])  # losses: a clear quadcopter window (p ~ 0.9993)
FW = np.array([0.8, 0.0, 0.8])
HELI = np.array([0.8, 0.8, 0.0])
SPLIT = np.array([0.0, 0.8, 0.02])  # quadcopter by a hair over helicopter: unresolved rotorcraft


def _p(**kw: float) -> dict[str, float]:
    return {c: kw.get(c.replace("-", "_"), 0.0) for c in CLASSES}


# --- decide ---------------------------------------------------------------------------------------


def test_decide_gives_a_class_or_rotorcraft():
    assert decide(_p(quadcopter=0.95, fixed_wing=0.01, helicopter=0.04)) == ("quadcopter", 0.95)
    assert decide(_p(quadcopter=0.04, fixed_wing=0.01, helicopter=0.95)) == ("helicopter", 0.95)
    assert decide(_p(quadcopter=0.9, fixed_wing=0.0, helicopter=0.1)) == ("quadcopter", 0.9)  # >= confident
    label, conf = decide(_p(quadcopter=0.6, fixed_wing=0.05, helicopter=0.35))
    assert label == ROTORCRAFT and conf == pytest.approx(0.95)  # both rotorcraft together
    label, conf = decide(_p(quadcopter=0.3, fixed_wing=0.4, helicopter=0.3))
    assert (label, conf) == ("fixed-wing", 0.4)  # fixed-wing has no sibling: the best fit, however unsure
    label, conf = decide({})
    assert label == AMBIGUOUS and math.isnan(conf)
    # the confident level is the config's
    assert decide(_p(quadcopter=0.8, helicopter=0.2), VerdictConfig(confident=0.75))[0] == "quadcopter"
    assert decide(_p(quadcopter=0.8, helicopter=0.2))[0] == ROTORCRAFT


# --- is_mismatch ------------------------------------------------------------------------------------


@pytest.mark.parametrize("declared, verdict, confidence, expected", [
    ("quadcopter", "fixed-wing", 0.95, True),  # a confident class unlike the declared one
    ("fixed-wing", "quadcopter", 0.95, True),
    ("helicopter", "quadcopter", 0.95, True),  # a confident resolved rotorcraft class counts too
    ("quadcopter", "fixed-wing", 0.89, False),  # not confident
    ("quadcopter", "fixed-wing", float("nan"), False),
    ("quadcopter", "fixed-wing", None, False),
    ("quadcopter", "quadcopter", 0.99, False),  # the declared class
    ("fixed-wing", ROTORCRAFT, 0.99, True),  # certainly no fixed-wing, which rotorcraft unresolved
    ("fixed-wing", ROTORCRAFT, 0.85, False),
    ("quadcopter", ROTORCRAFT, 0.99, False),  # rotorcraft includes the declared class
    ("helicopter", ROTORCRAFT, 0.99, False),
    ("quadcopter", AMBIGUOUS, 0.99, False),
    ("quadcopter", INVALID, 0.99, False),
    ("fixed-wing", UNFAMILIAR, 0.99, False),
    ("quadcopter", VTOL, 0.99, False),
    ("vtol", "fixed-wing", 0.99, False),  # a declared VTOL flies both ways
    ("vtol", "quadcopter", 0.99, False),
    (None, "fixed-wing", 0.99, False),  # undeclared: nothing to contradict
    ("generic", "fixed-wing", 0.99, False),
    ("fixed-wing", None, 0.99, False),
])
def test_is_mismatch_cases(declared, verdict, confidence, expected):
    assert is_mismatch(declared, verdict, confidence, CLASSES) is expected


def test_is_mismatch_is_reexported_by_the_monitor_with_the_new_signature():
    from mavclass.live.monitor import is_mismatch as live

    assert live("fixed-wing", ROTORCRAFT, 0.99, CLASSES) and not live("helicopter", ROTORCRAFT, 0.99, CLASSES)
    assert is_mismatch("quadcopter", "fixed-wing", 0.8, CLASSES, VerdictConfig(confident=0.75))


# --- judge_windows ----------------------------------------------------------------------------------


def test_judge_windows_gate_informative_and_classes():
    losses = np.stack([QUAD, QUAD, QUAD, SPLIT, FW, [np.nan, 0.1, 0.1]])
    informative = np.array([True, True, False, True, True, True])
    gate = ["", "not armed: the vehicle reports disarmed for 100% of the window", "", "", "", ""]
    v = judge_windows(losses, informative, gate, CLASSES, GAMMA)
    assert len(v) == 6
    assert v.labels == ["quadcopter", INVALID, AMBIGUOUS, ROTORCRAFT, "fixed-wing", AMBIGUOUS]
    assert v.reasons[1] == gate[1]  # the gate's reason, verbatim
    assert "no dynamics" in v.reasons[2] and "no valid samples" in v.reasons[5]
    assert v.reasons[0] == v.reasons[3] == v.reasons[4] == ""
    for i in (1, 2, 5):  # not judged: uniform, no confidence
        np.testing.assert_allclose(v.probabilities[i], 1 / 3)
        assert math.isnan(v.confidences[i])
    assert v.confidences[0] > 0.99 and v.confidences[3] > 0.99  # rotorcraft: both rotorcraft classes
    assert max(v.probabilities[3, 0], v.probabilities[3, 2]) < 0.9
    np.testing.assert_allclose(v.probabilities.sum(1), 1.0)
    assert list(v.evidence) == [True, False, False, True, True, False]


def test_judge_windows_residual_limit_makes_unfamiliar():
    far = QUAD + 2.0  # quadcopter still the best fit, but with a loss of 2.0
    cal = Calibration(residual_limit={"quadcopter": 1.0, "fixed-wing": 5.0, "helicopter": 1.0})
    v = judge_windows(np.stack([far, QUAD, FW + 2.0]), np.ones(3, bool), ["", "", ""], CLASSES, GAMMA, cal)
    assert v.labels == [UNFAMILIAR, "quadcopter", "fixed-wing"]
    assert "beyond" in v.reasons[0] and "quadcopter" in v.reasons[0]
    assert list(v.evidence) == [False, True, True]
    # a sibling rotorcraft that fits within its own limit keeps the window familiar (as a rotorcraft)
    cal.residual_limit["helicopter"] = far[2] + 0.1
    assert judge_windows(far[None], np.ones(1, bool), [""], CLASSES, GAMMA, cal).labels != [UNFAMILIAR]
    # without limits (an uncalibrated model) the same window is a class
    assert judge_windows(far[None], np.ones(1, bool), [""], CLASSES, GAMMA).labels == ["quadcopter"]


def test_a_window_fitted_only_as_a_shaking_airframe_is_never_confident_alone():
    """Between the smooth-flight limit and the residual limit (real airframes' wobble) a window is
    judged, with its classes in the same order, but below the confident threshold: no window MISMATCH,
    no confident VTOL phase from it. Its losses still count for the vehicle."""
    shaky = HELI + 1.5  # helicopter best by 0.8, every class fitted 1.5 worse than smooth flight
    cal = Calibration(residual_limit={"quadcopter": 3.0, "fixed-wing": 3.0, "helicopter": 3.0},
                      clean_limit={"quadcopter": 1.0, "fixed-wing": 3.0, "helicopter": 1.0})
    smooth = Calibration(residual_limit=cal.residual_limit)
    v = judge_windows(np.stack([shaky, HELI]), np.ones(2, bool), ["", ""], CLASSES, GAMMA, cal)
    before = judge_windows(shaky[None], np.ones(1, bool), [""], CLASSES, GAMMA, smooth)
    assert before.labels == ["helicopter"] and before.confidences[0] > 0.99
    assert v.labels[0] in ("helicopter", ROTORCRAFT) and v.confidences[0] <= 0.89
    assert "shaking airframe" in v.reasons[0] and list(v.evidence) == [True, True]
    assert np.argmax(v.probabilities[0]) == 2 and v.probabilities[0].sum() == pytest.approx(1.0)
    assert v.labels[1] == "helicopter" and v.confidences[1] > 0.99 and v.reasons[1] == ""
    assert not is_mismatch("quadcopter", v.labels[0], v.confidences[0], CLASSES)
    # a sibling that fits as smooth flight does keeps the window as it was
    sib = np.array([0.9, 3.0, 1.4])
    assert judge_windows(sib[None], np.ones(1, bool), [""], CLASSES, GAMMA, cal).reasons == [""]


# --- judge_vehicle / judge_log ------------------------------------------------------------------------


def _evidence(windows: list[tuple[str, float, np.ndarray, str]], seconds: float = 10.0) -> VehicleEvidence:
    ev = VehicleEvidence(len(CLASSES))
    for i, (verdict, conf, losses, reason) in enumerate(windows):
        ev.add_window(verdict, conf, losses, reason, t_end=(i + 1) * seconds, seconds=seconds)
    return ev


def test_judge_vehicle_before_any_window_says_nothing():
    vv = judge_vehicle(VehicleEvidence(3), CLASSES, GAMMA)
    assert vv.label is None and vv.mismatch is False


def test_judge_vehicle_all_invalid_gives_the_most_common_reason():
    ev = _evidence([(INVALID, math.nan, QUAD, "not armed: the vehicle reports disarmed for 100% of the window")] * 3
                   + [(INVALID, math.nan, QUAD, "on the ground: the vehicle reports itself landed")])
    vv = judge_vehicle(ev, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.label == INVALID and vv.reason == "not armed (3 of 4 windows)"
    assert math.isnan(vv.confidence) and vv.mismatch is False and vv.evidence_windows == 0
    assert ev.invalid_reasons == {"not armed": 3, "on the ground": 1}


def test_judge_vehicle_ambiguous_without_motion():
    vv = judge_vehicle(_evidence([(AMBIGUOUS, math.nan, QUAD, "no dynamics")] * 3
                                 + [(INVALID, math.nan, QUAD, "not armed: x")]), CLASSES, GAMMA)
    assert vv.label == AMBIGUOUS and "no motion" in vv.reason


def test_judge_vehicle_unfamiliar_majority():
    ev = _evidence([(UNFAMILIAR, math.nan, QUAD, "beyond")] * 3 + [("quadcopter", 0.99, QUAD, "")] * 2)
    vv = judge_vehicle(ev, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.label == UNFAMILIAR and "3 of 5" in vv.reason and vv.mismatch is False
    # a minority of unfamiliar windows does not hide the class
    ev = _evidence([(UNFAMILIAR, math.nan, QUAD, "beyond")] * 2 + [("quadcopter", 0.99, QUAD, "")] * 3)
    assert judge_vehicle(ev, CLASSES, GAMMA).label == "quadcopter"


def test_judge_vehicle_vtol_phases():
    ev = _evidence([("fixed-wing", 0.99, FW, "")] * 5 + [("quadcopter", 0.99, QUAD, "")] * 4
                   + [(ROTORCRAFT, 0.99, SPLIT, "")] * 2)
    vv = judge_vehicle(ev, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.label == VTOL and vv.phases == {"fixed-wing": 5, ROTORCRAFT: 6}
    assert vv.mismatch is False and "phases" in vv.reason
    # too few rotorcraft windows for a phase: the flight's loss evidence decides (fixed-wing)
    ev = _evidence([("fixed-wing", 0.99, FW, "")] * 20 + [("quadcopter", 0.99, QUAD, "")] * 2)
    assert judge_vehicle(ev, CLASSES, GAMMA).label == "fixed-wing"


def test_a_confident_phase_of_the_declared_kind_below_the_vtol_share_is_no_mismatch():
    """Issue 19: a quadplane declared fixed-wing (as ArduPlane 4.0 declares its quadplanes) that hovers
    most of a windy flight and flies 7 confident fixed-wing windows, fewer than the VTOL rule's share,
    is a rotorcraft by its losses, but its declaration is no spoof: no MISMATCH, and the reason says why.
    Two such windows (a multirotor's stray ones) do not spare a spoofer."""
    ev = _evidence([("fixed-wing", 0.99, FW, "")] * 7 + [("quadcopter", 0.99, QUAD, "")] * 60)
    vv = judge_vehicle(ev, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.label in ("quadcopter", ROTORCRAFT) and vv.confidence >= 0.9
    assert vv.mismatch is False and "7 confident fixed-wing" in vv.reason and "no MISMATCH" in vv.reason
    stray = _evidence([("fixed-wing", 0.99, FW, "")] * 2 + [("quadcopter", 0.99, QUAD, "")] * 60)
    vv = judge_vehicle(stray, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.mismatch is True and "2 confident fixed-wing" in vv.reason
    # a phase of a third kind spares nothing: a quadcopter declared a helicopter is still flagged
    vv = judge_vehicle(ev, CLASSES, GAMMA, declared_class="helicopter")
    assert (vv.label == "quadcopter") is vv.mismatch


def test_judge_vehicle_mismatch_against_the_declared_class():
    ev = _evidence([("fixed-wing", 0.99, FW, "")] * 3)
    assert judge_vehicle(ev, CLASSES, GAMMA, declared_class="quadcopter").mismatch is True
    assert judge_vehicle(ev, CLASSES, GAMMA, declared_class="fixed-wing").mismatch is False
    assert judge_vehicle(ev, CLASSES, GAMMA, declared_class=None).mismatch is False
    split = _evidence([(ROTORCRAFT, 0.99, SPLIT, "")] * 3)
    vv = judge_vehicle(split, CLASSES, GAMMA, declared_class="fixed-wing")
    assert vv.label == ROTORCRAFT and vv.confidence > 0.99 and vv.mismatch is True
    assert judge_vehicle(split, CLASSES, GAMMA, declared_class="helicopter").mismatch is False


def test_thirty_identical_windows_do_not_reach_certainty_under_a_calibration_with_floor_and_exponent():
    """Correlated windows: with a flight exponent < 1 and a floor, 30 look-alike windows stay short of 1.00."""
    losses = np.array([0.05, 0.0, 0.05])  # fixed-wing best by a small margin in each window
    ev = _evidence([("fixed-wing", 0.6, losses, "")] * 30)
    assert ev.windows == 30 and ev.covered == pytest.approx(30.0)
    floor = 0.03
    cal = Calibration(window_temperature=1.0, flight_exponent=0.3, floor=floor, fitted_on={"test": True})
    vv = judge_vehicle(ev, CLASSES, GAMMA, cal)
    assert vv.label == "fixed-wing"
    assert vv.confidence < 1.0 - floor  # short of even the floor's ceiling (1 - 2/3 floor)
    assert f"{vv.confidence:.2f}" != "1.00"
    # the same windows as independent evidence (the identity calibration) do reach 1.00
    independent = judge_vehicle(ev, CLASSES, GAMMA)
    assert independent.confidence > 0.999 > vv.confidence


def test_judge_log_feeds_windows_in_time_order_and_matches_judge_vehicle():
    losses = np.stack([FW, QUAD, FW, FW])
    v = judge_windows(losses, np.ones(4, bool), ["", "", "", ""], CLASSES, GAMMA)
    t_start = np.array([30.0, 0.0, 10.0, 20.0])
    vv, ev = judge_log(v, t_start, 10.0, np.array([False, True, False, False]), CLASSES, GAMMA,
                       declared_class="quadcopter")
    assert ev.windows == 4 and ev.manoeuvring == 1 and ev.covered == pytest.approx(4.0)
    np.testing.assert_allclose(ev.sums, losses.sum(0))
    assert vv.label == "fixed-wing" and vv.mismatch is True and vv.evidence_windows == 4
    assert vv.counts == {"fixed-wing": 3, "quadcopter": 1}
    assert DEFAULT_CONFIG.confident == 0.9


def test_a_fixed_wing_fit_flown_nose_down_is_not_wing_borne():
    """Issue 20 item 3: a helicopter at speed (nose 10 deg below its path) whose window the fixed-wing
    fits best is unfamiliar, never fixed-wing evidence; a wing at +3 deg is fixed-wing."""
    import numpy as np

    from mavclass.telemetry.motion import not_wing_borne, pitch_above_path_deg
    from mavclass.verdicts.verdict import UNFAMILIAR, judge_windows

    states = np.zeros((4, 50, 12))
    states[:, :, 3] = 15.0  # level flight north at 15 m/s
    states[0, :, 7] = np.radians(-10.0)
    states[1, :, 7] = np.radians(3.0)
    states[2, :, 7] = np.radians(3.0)
    states[2, :, 8] = np.pi  # the nose points south: flying tail first
    states[3, :, 7] = np.radians(40.0)  # 40 deg nose up in level flight: beyond any stall
    nose = pitch_above_path_deg(states)
    assert nose[:2] == pytest.approx([-10.0, 3.0])
    wing = not_wing_borne(states)
    assert wing[1] == "" and "nose down" in wing[0] and "tail first" in wing[2] and "stall" in wing[3]
    losses = np.tile([0.5, 0.05, 0.5], (4, 1))
    names = ["quadcopter", "fixed-wing", "helicopter"]
    v = judge_windows(losses, np.ones(4, bool), [""] * 4, names, 10.0, wing_reasons=wing)
    assert v.labels == [UNFAMILIAR, "fixed-wing", UNFAMILIAR, UNFAMILIAR] and "not wing-borne" in v.reasons[0]
    slow = states.copy()
    slow[:, :, 3] = 3.0  # too slow for the path rules: only stall is judged
    assert np.isnan(pitch_above_path_deg(slow)).all()
    assert not_wing_borne(slow)[:3] == ["", "", ""] and "slow" in not_wing_borne(slow)[3]


def test_a_slow_window_hanging_nose_up_is_not_wing_borne():
    """Issue 19: a multirotor holding station tail to a strong wind hangs 20 deg nose up at no ground
    speed (ArduPilot SITL, 8-10 m/s); no wing is that far beyond stall. A wing slow over the ground
    in a headwind at 10 deg, or climbing 3 m/s at 25 deg (its air path up to 30 deg), is not ruled out."""
    import numpy as np

    from mavclass.telemetry.motion import not_wing_borne, slow_nose_up_deg

    states = np.zeros((4, 50, 12))
    states[:, :, 3] = 0.3  # almost still over the ground
    states[0, :, 7] = np.radians(20.0)
    states[1, :, 7] = np.radians(10.0)
    states[2, :, 7] = np.radians(25.0)
    states[2, :, 5] = -3.0  # climbing: NED down velocity
    states[3, :, 7] = np.radians(20.0)
    states[3, 10:, 3] = 12.0  # mostly fast: the path rules judge it, and 20 deg above a level path is a wing's
    assert slow_nose_up_deg(states)[:3] == pytest.approx([20.0, 10.0, -5.0])
    wing = not_wing_borne(states)
    assert "nose up while slow" in wing[0] and wing[1:] == ["", "", ""]
