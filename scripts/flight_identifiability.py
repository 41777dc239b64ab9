#!/usr/bin/env python
"""How well can a whole flight tell a quadcopter from a helicopter? (issue 20 item 1)

    python scripts/flight_identifiability.py --per-class 40 --seed 21 --out docs/img/flight-identifiability.png

One 10-s window cannot: a helicopter hanging at its tail-rotor roll trim and a
multirotor leaning into a side wind have the same state (docs/airframes.md). A
flight whose heading changes can, because the trim turns with the vehicle and
the wind does not. This script flies fresh randomised, gusty missions of both
rotorcraft from the ground (seed printed) for several flight lengths and
telemetry rates and reports, per flight:

- **tool**: the verdict ``mavclass label`` gives the flight (the shipped model, or
  ``--model``; its calibration decides whether the trim evidence is used);
- **trim**: the body roll trim fitted from telemetry (mavclass.verdicts.trim_evidence)
  and the helicopter probability it alone gives;
- **oracle**: the same fit on the simulator's true states with the true wind
  (gusts included) removed from the velocity: the ceiling of this evidence.

Scores are grouped by flight length, rate and the heading spread of the steady
flight (< 45, 45-90, >= 90 deg): resolved share (a class rather than
``rotorcraft``), right where resolved, confident errors (wrong at >= 0.9).
"""

from __future__ import annotations

import time
from pathlib import Path

import click
import numpy as np
import pandas as pd

from mavclass.labelling.fleet import DEFAULT_HOP, summarise_track
from mavclass.model.classifier import Classifier
from mavclass.telemetry.fastpath import windows_from_batch
from mavclass.telemetry.trim import trim_rows
from mavclass.training.sources import window_groups
from mavclass.verdicts.trim_evidence import TrimEvidence, helicopter_share
from sim.scenarios.missions import fly_missions

ROTORCRAFT = ("quadcopter", "helicopter")
CONFIDENT = 0.9


def oracle_fit(states: np.ndarray, derivs: np.ndarray, wind: np.ndarray, rate: float, se_scale: float):
    """The trim fit of one flight's true states with the true wind taken out of the velocity."""
    s = states.copy()
    s[:, 3:5] -= wind[:, 0:2]
    n = int(10 * rate)
    k = len(s) // n
    rows = trim_rows(s[: k * n].reshape(k, n, 12), derivs[: k * n].reshape(k, n, 12), rate, float(s[:, 2].max()))
    ev = TrimEvidence()
    for i in range(k):
        ev.add(rows, i, 1.0, (i + 1) * n / rate)
    return ev.fit(se_scale)


def spread_bin(deg: float) -> str:
    if not np.isfinite(deg) or deg < 45:
        return "<45"
    return "45-90" if deg < 90 else ">=90"


def fly(classifier: Classifier, per_class: int, seconds: float, rate: float, seed: int) -> list[dict]:
    names = classifier.class_names
    cal = classifier.calibration
    rows = []
    for c, name in enumerate(ROTORCRAFT):
        rng = np.random.default_rng([seed, int(seconds), c])
        mf = fly_missions(name, per_class, seconds + 12.0, 100.0, rng, start="beginning")
        truth_trim = (np.degrees(np.asarray(mf.drawn.limits.get("trim_roll", np.zeros(per_class))))
                      if mf.drawn is not None else np.zeros(per_class))
        wb = windows_from_batch(mf.batch, rate, rate, 0.0, rng=np.random.default_rng(seed + 1),
                                seconds=classifier.window_seconds, rate=classifier.rate,
                                hop=classifier.window_seconds * DEFAULT_HOP)
        result = classifier.classify(wb)
        flight = window_groups(wb, per_class, 0)
        for f in range(per_class):
            idx = np.flatnonzero(flight == f)
            if not len(idx):
                continue
            row, _, _ = summarise_track("", (f, 1), None, wb.subset(idx), result.subset(idx), names,
                                        gamma=classifier.gamma, calibration=cal)
            fit_o = oracle_fit(mf.batch.states[f], mf.batch.derivatives[f], mf.wind[f], 100.0,
                               cal.trim_se_scale or 1.0)
            rows.append({
                "class": name, "seconds": seconds, "rate": rate, "label": row["label"],
                "confidence": row["confidence"], "p_helicopter": row.get("p_helicopter", np.nan),
                "trim_deg": row["roll_trim_deg"], "trim_se_deg": row["roll_trim_se_deg"],
                "heading_spread_deg": row["heading_spread_deg"], "true_trim_deg": float(truth_trim[f]),
                "p_heli_trim": _share(row, cal.trim_wind_fraction) if np.isfinite(row["roll_trim_deg"]) else 0.5,
                "p_heli_oracle": helicopter_share(fit_o, cal.trim_wind_fraction),
                "wind": float(np.linalg.norm(mf.wind_estimate[f][:2])),
            })
    return rows


def _share(row: dict, wind_fraction: float) -> float:
    """The trim evidence alone (no network), as the verdict layer weighs it; the label row carries
    no wind lean, so this is the calm-air reading of the fit."""
    from mavclass.verdicts.trim_evidence import TrimFit

    return helicopter_share(TrimFit(row["roll_trim_deg"], row["roll_trim_se_deg"], 0.0, 0.0,
                                    row["heading_spread_deg"]), wind_fraction)


def score(df: pd.DataFrame) -> dict:
    """Resolved share, right where resolved and confident errors for the tool and the two fits."""
    out = {"flights": len(df)}
    rotor = df["label"].isin([*ROTORCRAFT, "rotorcraft"])
    resolved = df["label"].isin(ROTORCRAFT)
    out["tool_resolved"] = float(resolved.mean()) if len(df) else np.nan
    out["tool_right_resolved"] = float((df.loc[resolved, "label"] == df.loc[resolved, "class"]).mean()) if resolved.any() else np.nan
    wrong = df["label"].isin([*ROTORCRAFT, "fixed-wing"]) & (df["label"] != df["class"])
    out["tool_confident_errors"] = float((wrong & (df["confidence"] >= CONFIDENT)).mean()) if len(df) else np.nan
    out["tool_coarse_right"] = float(rotor.mean()) if len(df) else np.nan
    for k in ("trim", "oracle"):
        p = df[f"p_heli_{k}"].to_numpy(float)
        says = np.where(p >= CONFIDENT, "helicopter", np.where(p <= 1 - CONFIDENT, "quadcopter", ""))
        res = says != ""
        out[f"{k}_resolved"] = float(res.mean()) if len(df) else np.nan
        out[f"{k}_right_resolved"] = float((says[res] == df["class"].to_numpy()[res]).mean()) if res.any() else np.nan
    return out


@click.command()
@click.option("--per-class", type=int, default=40, show_default=True, help="Flights per rotorcraft class and setting.")
@click.option("--seed", type=int, default=21, show_default=True)
@click.option("--lengths", default="60,120,180,300", show_default=True, help="Flight lengths, s.")
@click.option("--rates", default="25,4", show_default=True, help="Telemetry rates, Hz.")
@click.option("--model", default=None, help="Model file (default: the shipped one).")
@click.option("--csv", "csv_out", type=click.Path(dir_okay=False), default=None, help="Every flight's row.")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Figure (PNG).")
def main(per_class: int, seed: int, lengths: str, rates: str, model: str | None, csv_out: str | None,
         out: str | None) -> None:
    """Flight-level quadcopter-against-helicopter scores, by length, rate and heading spread."""
    clf = Classifier.load(model) if model else Classifier.load()
    click.echo(f"seed {seed}; {per_class} flights per class and setting; model calibration trim_se_scale "
               f"{clf.calibration.trim_se_scale:.3g}")
    rows = []
    t0 = time.perf_counter()
    for seconds in (float(v) for v in lengths.split(",")):
        for rate in (float(v) for v in rates.split(",")):
            rows += fly(clf, per_class, seconds, rate, seed)
            click.echo(f"  {seconds:g} s at {rate:g} Hz done ({time.perf_counter() - t0:.0f} s)")
    df = pd.DataFrame(rows)
    df["spread"] = df["heading_spread_deg"].map(spread_bin)
    if csv_out:
        df.to_csv(csv_out, index=False)
    table = []
    for (sec, rate, spread), g in df.groupby(["seconds", "rate", "spread"]):
        table.append({"seconds": sec, "rate": rate, "spread": spread, **score(g)})
    for (sec, rate), g in df.groupby(["seconds", "rate"]):
        table.append({"seconds": sec, "rate": rate, "spread": "all", **score(g)})
    tab = pd.DataFrame(table).sort_values(["rate", "seconds", "spread"])
    with pd.option_context("display.width", 200, "display.max_columns", 20, "display.float_format", "{:.2f}".format):
        click.echo(tab.to_string(index=False))
    if out:
        _plot(tab, out)
        click.echo(f"wrote {out}")


def _plot(tab: pd.DataFrame, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, rate in zip(axes, sorted(tab["rate"].unique(), reverse=True), strict=False):
        for spread, style in (("all", "-"), (">=90", "--"), ("<45", ":")):
            g = tab[(tab["rate"] == rate) & (tab["spread"] == spread)].sort_values("seconds")
            if len(g):
                ax.plot(g["seconds"], g["tool_resolved"], "o" + style, color="C0", label=f"tool resolved ({spread})")
                ax.plot(g["seconds"], g["oracle_resolved"], "s" + style, color="C2", label=f"oracle resolved ({spread})")
                ax.plot(g["seconds"], g["tool_right_resolved"], "^" + style, color="C3",
                        label=f"tool right where resolved ({spread})")
        ax.set_title(f"{rate:g} Hz telemetry")
        ax.set_xlabel("flight length, s")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("share of rotorcraft flights")
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
