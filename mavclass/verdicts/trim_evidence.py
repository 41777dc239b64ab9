"""Flight-level evidence of a tail rotor: the body-fixed roll trim, with its uncertainty.

A flight's steady bins (:mod:`mavclass.telemetry.trim`) are pooled into one
least-squares fit of a body-fixed lean (w0: right, u0: forward) beside a
world-fixed wind and forward and sideways drag slopes. Only a flight whose heading changes
separates the two; the fit's own covariance says how well it did, so a flight
flown on one heading gives no evidence, and the evidence grows as headings
accumulate (live "since seen" and whole logs alike).

The classes' trims are physical, not fitted to any log:
- a multirotor has no body-fixed side force: w0 is the level error of its
  attitude estimate, sd ``LEVEL_SD_DEG`` = 0.7 deg (an accelerometer level
  calibration and AHRS_TRIM leave about +-1.4 deg at 2 sd);
- a single-rotor helicopter hangs at its hover roll trim against the tail
  rotor: ArduPilot's ATC_HOVR_ROL_TRM defaults to 3 deg (range 0-10; SITL
  TradHeli flights fit 2.7-5.1 deg), either sign with the rotor's direction:
  |w0| uniform in ``HELI_TRIM_DEG`` (1-7 deg), plus the level error. A helicopter
  trimmed under about 1.5 deg is within a multirotor's level error: it stays
  ``rotorcraft`` rather than being named either.

A fit whose offset lies beyond any helicopter's trim (``MAX_TRIM_DEG``) is not
explained by either and gives no evidence; ``MODEL_SD_DEG`` is added to the
fit's standard error for what the linear drag law leaves out. These numbers
are the prior; ``se_scale`` (the calibration's ``trim_se_scale``) is fitted on
held-out simulated flights so that the fit's z-scores have unit spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mavclass.telemetry.trim import GRADIENT, HEADING_BINS, N_PARAMS, TrimRows, heading_spread_deg

LEVEL_SD_DEG = 0.7
HELI_TRIM_DEG = (1.0, 7.0)
MAX_TRIM_DEG = 8.0
MODEL_SD_DEG = 0.5
MIN_ROWS = 40  # 20 steady seconds before the fit is tried
GRADIENT_RIDGE = 0.1  # rows' worth of prior on the wind gradient's leans (0 +- 0.05 rad per 10 m against
#                       a row's 0.015 rad): a flight flown at one height leaves them to the constant wind


@dataclass
class TrimFit:
    """The flight's body-fixed lean: ``roll_trim_deg`` (w0 as an angle) and its standard error."""

    roll_trim_deg: float
    se_deg: float
    pitch_trim_deg: float
    steady_seconds: float
    heading_spread_deg: float
    wind_lean_deg: float = 0.0  # the world-fixed lean the wind gave (its drag against the air)
    inflation: float = 1.0  # w0's variance inflation from the wind and drag terms (>= 1)
    ols_se_deg: float = math.nan  # the fit's own standard error, from its covariance (unscaled)
    jackknife_se_deg: float = math.nan  # over the folds (NaN: fewer than MIN_JACKKNIFE_FOLDS could be left out)

    def scaled(self, se_scale: float) -> TrimFit:
        """The fit with ``se_deg`` = max(se_scale x the fit's own error, the jackknife's). The scale
        (calibrated on flights too short for a jackknife) corrects the covariance for residuals
        that are not independent; the jackknife measures the spread between parts of the flight
        itself, so it is not scaled again."""
        ols = se_scale * (self.ols_se_deg if math.isfinite(self.ols_se_deg) else self.se_deg)
        se = max(ols, self.jackknife_se_deg) if math.isfinite(self.jackknife_se_deg) else ols
        return replace(self, se_deg=se)

    def to_dict(self) -> dict:
        return {"roll_trim_deg": self.roll_trim_deg, "se_deg": self.se_deg, "pitch_trim_deg": self.pitch_trim_deg,
                "steady_seconds": self.steady_seconds, "heading_spread_deg": self.heading_spread_deg,
                "wind_lean_deg": self.wind_lean_deg, "inflation": self.inflation,
                "ols_se_deg": self.ols_se_deg, "jackknife_se_deg": self.jackknife_se_deg}


# The flight's steady data in N_FOLDS interleaved folds, for a jackknife error: fold k holds the
# windows ending in FOLD_SECONDS blocks k, k + N_FOLDS, ... of the flight. Blocks are long against the
# gusts and the autopilot's loops (a few seconds), so folds are close to independent; eight of them
# give the error estimate 7 degrees of freedom (four gave 3, and one fold that alone held the
# flight's few headings could triple a helicopter's error: SITL TradHelis at 3.0 +- 0.6-0.8 deg,
# +- 0.2 with eight folds, on flights held out from calibration)
N_FOLDS = 8
FOLD_SECONDS = 20.0
MIN_JACKKNIFE_FOLDS = 3  # fewer parts leave the error estimate under 2 degrees of freedom


def _solve(xtx: np.ndarray, xty: np.ndarray, yty: float, rows: float
           ) -> tuple[np.ndarray, float, float, float] | None:
    """(beta, sigma^2, var(w0), w0's variance inflation) of one least-squares system, None when it is
    singular. The inflation, cov[0, 0] xtx[0, 0], says how much the wind and drag terms confound
    w0: 1 when the headings separate them fully, large when the heading hardly changed."""
    xtx = xtx.copy()
    xtx[GRADIENT, GRADIENT] += GRADIENT_RIDGE * np.eye(GRADIENT.stop - GRADIENT.start)
    try:
        cov = np.linalg.inv(xtx)
    except np.linalg.LinAlgError:
        return None
    if not np.isfinite(cov).all() or np.linalg.cond(xtx) > 1e12:
        return None
    beta = cov @ xty
    sse = max(yty - float(beta @ xty), 0.0)
    sigma2 = sse / max(rows - N_PARAMS, 1.0)
    return beta, sigma2, sigma2 * max(float(cov[0, 0]), 0.0), max(float(cov[0, 0] * xtx[0, 0]), 1.0)


@dataclass
class TrimEvidence:
    """Pooled regression sums of a vehicle's evidence windows, kept per fold (bounded: a few hundred
    floats). The folds give a jackknife standard error beside the fit's own: a real flight the
    model does not describe (a drag law, a wind or an estimator it leaves out) gives folds that
    disagree, and its trim is then as uncertain as their spread says, not as the residuals say."""

    xtx: np.ndarray = field(default_factory=lambda: np.zeros((N_FOLDS, N_PARAMS, N_PARAMS)))
    xty: np.ndarray = field(default_factory=lambda: np.zeros((N_FOLDS, N_PARAMS)))
    yty: np.ndarray = field(default_factory=lambda: np.zeros(N_FOLDS))
    fold_rows: np.ndarray = field(default_factory=lambda: np.zeros(N_FOLDS))
    headings: np.ndarray = field(default_factory=lambda: np.zeros(HEADING_BINS))
    added: int = 0

    @property
    def rows(self) -> float:
        return float(self.fold_rows.sum())

    def add(self, rows: TrimRows, i: int, weight: float = 1.0, t: float | None = None) -> None:
        """Add window ``i`` of ``rows`` (ending at ``t`` s, for its fold), weighted by the share of its
        data not counted before."""
        if weight <= 0 or not np.isfinite(rows.yty[i]) or rows.rows[i] <= 0:
            return
        k = (int(t // FOLD_SECONDS) if t is not None and math.isfinite(t) else self.added) % N_FOLDS
        self.added += 1
        self.xtx[k] += weight * rows.xtx[i]
        self.xty[k] += weight * rows.xty[i]
        self.yty[k] += weight * float(rows.yty[i])
        self.fold_rows[k] += weight * float(rows.rows[i])
        self.headings += rows.headings[i]

    def fit(self, se_scale: float = 1.0) -> TrimFit | None:
        """The least-squares fit, or None with too little steady flight or a singular design. Its
        standard error is the larger of the fit's own (times ``se_scale``) and the jackknife's over
        the folds (:meth:`TrimFit.scaled`)."""
        if self.rows < MIN_ROWS:
            return None
        xtx, xty, yty, rows = self.xtx.sum(0), self.xty.sum(0), float(self.yty.sum()), self.rows
        total = _solve(xtx, xty, yty, rows)
        if total is None:
            return None
        beta, _, var, inflation = total
        loo = []
        for k in np.nonzero(self.fold_rows > 0)[0]:
            rest = rows - self.fold_rows[k]
            if rest < MIN_ROWS:
                continue
            part = _solve(xtx - self.xtx[k], xty - self.xty[k], yty - float(self.yty[k]), rest)
            if part is not None:
                loo.append(float(part[0][0]))
        jackknife = math.nan
        if len(loo) >= MIN_JACKKNIFE_FOLDS:
            m = len(loo)
            jackknife = math.degrees(math.sqrt((m - 1) / m * float(np.sum((np.array(loo) - np.mean(loo)) ** 2))))
        # the wind's lean at the flight's mean height (the side rows' sums give it): W0 alone is the
        # wind extrapolated to the track's zero height, far off when a flight stayed high
        side = xtx[4, 4] + xtx[5, 5]
        h_mean = float((xtx[4, 10] + xtx[5, 11]) / side) if side > 0 else 0.0
        lean = beta[2:6] + h_mean * beta[GRADIENT]
        wind = math.degrees(math.atan(math.sqrt(float(np.sum(lean**2)) / 2.0)))
        return TrimFit(math.degrees(math.atan(beta[0])), math.nan, math.degrees(math.atan(-beta[1])),
                       self.rows / 2.0, heading_spread_deg(self.headings), wind, inflation,
                       math.degrees(math.sqrt(var)), jackknife).scaled(se_scale)


def _normal(x: float, mu: float, sd: float) -> float:
    return math.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2.0 * math.pi))


def _uniform_normal(x: float, lo: float, hi: float, sd: float) -> float:
    """Density at ``x`` of a trim uniform in [lo, hi] seen through Gaussian noise ``sd``."""
    from scipy.stats import norm

    return float(norm.cdf((hi - x) / sd) - norm.cdf((lo - x) / sd)) / (hi - lo)


def helicopter_share(fit: TrimFit | None, wind_fraction: float = 0.0) -> float:
    """P(helicopter | the fit) against a multirotor, from even odds (0.5 when the fit says nothing).
    ``wind_fraction`` (the calibration's ``trim_wind_fraction``): the share of the wind's lean the
    model may miss, added to its error (in strong wind a helicopter's tail thrust and a
    multirotor's drag change with the heading to the wind, which the linear drag law leaves out)."""
    if fit is None or not math.isfinite(fit.roll_trim_deg) or not math.isfinite(fit.se_deg):
        return 0.5
    x = fit.roll_trim_deg
    if abs(x) > MAX_TRIM_DEG:
        return 0.5
    wind = wind_fraction * (fit.wind_lean_deg if math.isfinite(fit.wind_lean_deg) else 0.0)
    # the wind's unmodelled share reaches w0 through the same confounding as the noise does
    leak = fit.inflation if math.isfinite(fit.inflation) and fit.inflation >= 1.0 else 1.0
    sd = math.sqrt(LEVEL_SD_DEG**2 + fit.se_deg**2 + MODEL_SD_DEG**2 + wind**2 * leak)
    quad = _normal(x, 0.0, sd)
    lo, hi = HELI_TRIM_DEG
    heli = 0.5 * (_uniform_normal(x, lo, hi, sd) + _uniform_normal(-x, lo, hi, sd))
    total = quad + heli
    return 0.5 if total <= 0 else heli / total


def split_rotorcraft(probabilities: dict[str, float], share_heli: float, quad: str = "quadcopter",
                     heli: str = "helicopter") -> dict[str, float]:
    """The flight's probabilities with the trim evidence joined to the network's split: the odds of
    helicopter against quadcopter are multiplied by the trim's likelihood ratio (independent
    evidence: the network sees no heading), the group's share (fixed-wing against rotorcraft) kept."""
    if quad not in probabilities or heli not in probabilities or not 0.0 < share_heli < 1.0:
        return dict(probabilities)
    group = probabilities[quad] + probabilities[heli]
    if group <= 0:
        return dict(probabilities)
    ratio = share_heli / (1.0 - share_heli)
    ph, pq = probabilities[heli] * ratio, probabilities[quad]
    out = dict(probabilities)
    out[heli] = group * ph / (ph + pq)
    out[quad] = group * pq / (ph + pq)
    return out


def pool_flight(rows: TrimRows, index: np.ndarray, t_start: np.ndarray, seconds: float) -> TrimEvidence:
    """One flight's evidence from its windows ``index`` (starting at ``t_start``), each weighted by the
    share of its data not covered by an earlier one, as the verdict layer pools a log's windows."""
    ev = TrimEvidence()
    last_end = None
    for i in sorted(np.asarray(index, dtype=int).tolist(), key=lambda k: t_start[k]):
        end = float(t_start[i]) + seconds
        new = seconds if last_end is None else min(max(end - last_end, 0.0), seconds)
        last_end = end
        ev.add(rows, i, new / seconds if seconds > 0 else 1.0, end)
    return ev


def fit_se_scale(fits: list[TrimFit], floor: float = 1.0) -> float:
    """The factor that gives zero-trim flights' fitted trims unit z-score spread against the fits'
    own errors (robust: 1.4826 MAD), at least ``floor`` (a fit never claims more certainty than its
    own covariance)."""
    own = [(f.roll_trim_deg, f.ols_se_deg if math.isfinite(f.ols_se_deg) else f.se_deg) for f in fits]
    z = np.array([math.tan(math.radians(t)) / math.tan(math.radians(se))
                  for t, se in own if se > 0 and abs(t) < MAX_TRIM_DEG])
    if len(z) < 5:
        return floor
    return float(max(1.4826 * np.median(np.abs(z - np.median(z))), floor))


def fit_wind_fraction(fits: list[TrimFit], is_heli: list[bool], confident: float = 0.9,
                      grid: tuple[float, ...] = tuple(np.round(np.arange(0.0, 0.61, 0.025), 3))) -> float:
    """The smallest wind fraction with which no held-out rotorcraft flight's trim alone is
    confidently wrong (simulated and SITL flights with their true class)."""
    for frac in grid:
        wrong = 0
        for fit, heli in zip(fits, is_heli, strict=True):
            p = helicopter_share(fit, frac)
            wrong += (p >= confident and not heli) or (p <= 1.0 - confident and heli)
        if not wrong:
            return float(frac)
    return float(grid[-1])
