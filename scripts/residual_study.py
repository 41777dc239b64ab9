"""Where real flights' excess loss comes from: per target group, frequency band, log format and rate.

The shipped model's loss on a window is the weighted mean of its squared, standardised residuals
on the six dynamic targets (specific force ax, ay, az; angular accelerations dp, dq, dr). This
study splits the best class's loss into those two groups and into frequency bands (spectra of the
residuals on the window grid), on

(a) the flown logs of the dev set (``MANIFEST.csv`` rows with ``flight=yes``, by origin and format),
(b) simulated missions through the default telemetry world,
(c) the same flights through the autopilot world (:mod:`sim.mavlink.autopilot_world`), whole and
    with one part at a time (estimator, baro, AHRS, rates and held samples, the airframe's 0.5-5 Hz
    wobble of :mod:`sim.mavlink.wobble`), to see which part moves the simulated residuals toward
    the real ones,
(d) SITL logs (``--sitl DIR`` with ``.tlog`` / ``.bin`` files and a ``truth.csv`` of file,class).

Windows are cut every half window (as ``mavclass label`` cuts logs) and only evidence windows count:
valid for the validity gate and carrying motion. Run:

    python scripts/residual_study.py [--reallogs ../shared/reallogs] [--sitl /tmp/sitl_a] [--json F]

Figures go to ``docs/img/residual-study-*.png``. Residuals are read through the classifier's own
inference pieces (its normaliser, folded network and target weights), so they add up to its loss.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

import mavclass
from mavclass.telemetry.motion import STATIC_THRESHOLD
from mavclass.telemetry.windows import build_windows

GROUPS = {"specific force": (3, 4, 5), "angular acceleration": (9, 10, 11)}
BANDS = ((0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, 12.5))
ROTORCRAFT = ("quadcopter", "helicopter")


@dataclass
class Residuals:
    """Evidence windows of one data set: best-class loss, its group parts, and residual power per band."""

    name: str
    loss: list[float] = field(default_factory=list)  # the classifier's best-class loss (its 64 samples)
    group_loss: dict[str, list[float]] = field(default_factory=lambda: {g: [] for g in GROUPS})
    spectra: dict[str, list[np.ndarray]] = field(default_factory=lambda: {g: [] for g in GROUPS})
    classes: list[str] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list)  # per log (real / SITL)


def residuals(clf, states: np.ndarray, derivs: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-class losses (W, C) as the classifier computes them, and the weighted residuals (W, S, C, K)
    on every grid sample (K = the weighted targets), whose mean square is that loss (up to sampling)."""
    import torch

    from mavclass.model.features import make_inputs_targets, smooth_windows

    losses = clf.window_losses(states, derivs, rate=rate)
    infer = clf._inference()
    idx = np.arange(states.shape[1])
    out = []
    for lo in range(0, states.shape[0], 32):
        st, de = smooth_windows(states[lo:lo + 32], derivs[lo:lo + 32], rate, clf.bundle.smoothing_seconds, idx)
        x, y = make_inputs_targets(st, de, clf.bundle.feature_key)
        x[~np.isfinite(x)] = 0.0
        y[~np.isfinite(y)] = 0.0
        w, p = x.shape[:2]
        with torch.inference_mode():
            xb = clf._norm.inputs(torch.from_numpy(x).view(w * p, -1))
            yb = clf._norm.targets(torch.from_numpy(y))[..., infer.outputs]
            res = infer(xb).view(w, p, -1, len(infer.outputs)) - yb.unsqueeze(-2)
            out.append((res * clf._weights[infer.outputs].sqrt()).numpy().astype(np.float64))
    return losses, np.concatenate(out) if out else np.zeros((0, states.shape[1], 3, 6))


def add_windows(clf, data: Residuals, wb, gate: list[str], class_name: str, row: dict | None = None) -> None:
    """The evidence windows of ``wb`` into ``data``."""
    keep = np.flatnonzero((np.asarray(wb.motion) >= STATIC_THRESHOLD) & np.array([not g for g in gate], bool))
    if row is not None:
        row.update(windows=int(len(wb)), evidence=int(keep.size))
    if not keep.size:
        return
    wb = wb.subset(keep)
    losses, res = residuals(clf, wb.states, wb.derivatives, wb.rate)
    best = np.nanargmin(np.where(np.isfinite(losses), losses, np.inf), axis=1)
    outputs = clf._inference().outputs
    freqs = np.fft.rfftfreq(res.shape[1], 1.0 / wb.rate)
    for w in range(len(best)):
        r = res[w, :, best[w], :]  # (S, K)
        data.loss.append(float(losses[w, best[w]]))
        data.classes.append(class_name)
        for g, targets in GROUPS.items():
            cols = [outputs.index(t) for t in targets if t in outputs]
            sq = (r[:, cols] ** 2).sum(1)
            data.group_loss[g].append(float(sq.mean()))
            spec = (np.abs(np.fft.rfft(r[:, cols], axis=0)) ** 2).sum(1) / r.shape[0] ** 2
            spec[1:] *= 2.0  # one-sided: the bins add up to the mean square (Parseval)
            data.spectra[g].append(spec)
    data.freqs = freqs  # type: ignore[attr-defined]
    if row is not None:
        row.update(median_loss=float(np.median(losses[np.arange(len(best)), best])),
                   **{f"{g}_loss": float(np.mean(data.group_loss[g][-len(best):])) for g in GROUPS})


def log_windows(clf, path: Path, class_name: str, data: Residuals, extra: dict) -> None:
    """Every aircraft track of one log into ``data`` (one row per track)."""
    from mavclass.verdicts.validity import gate_windows

    try:
        tracks = mavclass.read_log(path)
    except Exception as exc:  # a study: note the log and go on
        data.rows.append({"file": path.name, "error": str(exc)[:120], **extra})
        return
    for key, tr in tracks.items():
        if len(tr.position) < 2 or len(tr.attitude) < 2:
            continue
        wb = build_windows(tr, clf.window_seconds, clf.rate, hop=clf.window_seconds / 2)
        row = {"file": path.name, "key": list(key), "format": path.suffix.lower().lstrip("."),
               "class": class_name, "position_hz": round(tr.rates()["position"], 1),
               "attitude_hz": round(tr.rates()["attitude"], 1), "source": tr.position_source, **extra}
        if len(wb):
            add_windows(clf, data, wb, gate_windows(wb, tr), class_name, row)
        data.rows.append(row)


def simulated(clf, batches: list, world: str, ranges, seed: int) -> Residuals:
    """Simulated flights through a telemetry world (``ranges`` for an autopilot world's parts)."""
    from mavclass.telemetry.track import FILE_CAPACITY, Track
    from mavclass.verdicts.validity import gate_windows
    from sim.mavlink.autopilot_world import autopilot_telemetry, draw_world
    from sim.mavlink.schedule import vehicle_telemetry

    data = Residuals(world)
    rng = np.random.default_rng(seed)
    for b in batches:
        for i in range(len(b)):
            loss = float(rng.uniform(0.0, 0.3))
            if ranges is None:  # the default world: one rate for both streams, log-uniform 4-50 Hz
                r = float(np.exp(rng.uniform(np.log(4.0), np.log(50.0))))
                tel = vehicle_telemetry(b.time, b.states[i], r, r, 0.1, rng)
            else:
                tel = autopilot_telemetry(b.time, b.states[i], draw_world(rng, ranges), rng)
            kp = rng.random(tel.position_time_ms.size) >= loss
            ka = rng.random(tel.attitude_time_ms.size) >= loss
            tr = Track.from_arrays(tel.position_time_ms[kp], tel.position[kp], tel.attitude_time_ms[ka],
                                   tel.attitude[ka], capacity=FILE_CAPACITY)
            wb = build_windows(tr, clf.window_seconds, clf.rate, hop=clf.window_seconds / 2)
            if len(wb):
                add_windows(clf, data, wb, gate_windows(wb, tr), b.airframe)
    return data


def autopilot_parts():
    """The whole autopilot world and each part alone (the others at their off values; rates always)."""
    from sim.mavlink.autopilot_world import AutopilotRanges

    full = AutopilotRanges()
    off = {"estimator": dict(gps_lag=(0.0, 0.0), gps_pos_noise=(0.0, 0.0), gps_vel_noise=(0.0, 0.0),
                             accel_noise=(0.0, 0.0)),
           "baro": dict(baro_noise=(0.0, 0.0), baro_drift=(0.0, 0.0)),
           "ahrs": dict(vibration=(0.0, 0.0), level_bias=(0.0, 0.0), gyro_noise=(0.0, 0.0)),
           "hold": dict(hold_share=(0.0, 0.0), jitter=(0.1, 0.1)),
           "wobble": dict(wobble=(0.0, 0.0))}
    parts = {"autopilot": full}
    everything_off = {k: v for d in off.values() for k, v in d.items()}
    parts["autopilot: rates only"] = replace(full, **everything_off)
    for name in off:
        others = {k: v for n, d in off.items() if n != name for k, v in d.items()}
        parts[f"autopilot: rates + {name}"] = replace(full, **others)
    return parts


def summary(data: Residuals, limit: dict, classes: tuple[str, ...] | None = None) -> dict:
    """Median loss, unfamiliar share, group shares and band shares of the windows of ``classes``."""
    sel = np.array([classes is None or c in classes for c in data.classes], bool)
    if not sel.any():
        return {"windows": 0}
    loss = np.asarray(data.loss)[sel]
    lim = np.array([limit.get(c, np.inf) for c, s in zip(data.classes, sel, strict=True) if s])
    out = {"windows": int(sel.sum()), "median_loss": float(np.median(loss)), "mean_loss": float(loss.mean()),
           "p90_loss": float(np.quantile(loss, 0.9)), "over_limit_share": float((loss > lim).mean())}
    freqs = data.freqs  # type: ignore[attr-defined]
    for g in GROUPS:
        gl = np.asarray(data.group_loss[g])[sel]
        spec = np.asarray(data.spectra[g])[sel].mean(0)
        out[f"{g}: mean"] = float(gl.mean())
        out[f"{g}: bands"] = {f"{lo:g}-{hi:g} Hz": float(spec[(freqs >= lo) & (freqs < hi + 1e-9)].sum())
                              for lo, hi in BANDS}
    return out


def figures(datasets: list[Residuals], sums: dict, out: Path, real_rows: list[dict]) -> list[str]:
    """Three PNGs: group split, residual spectra, real logs' loss against rate and format."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    names = [k for k in sums if sums[k].get("windows")]
    paths = []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    y = np.arange(len(names))
    left = np.zeros(len(names))
    for g, colour in zip(GROUPS, ("tab:blue", "tab:orange"), strict=True):
        v = np.array([sums[n][f"{g}: mean"] for n in names])
        ax.barh(y, v, left=left, color=colour, label=g)
        left += v
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("mean best-class loss of evidence windows (all grid samples)")
    ax.legend()
    ax.set_title("Where the loss sits: specific force against angular acceleration")
    fig.tight_layout()
    paths.append(str(out / "residual-study-groups.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, g in zip(axes, GROUPS, strict=True):
        for d in datasets:
            key = f"{d.name} [rotorcraft]"
            if key not in sums or not d.spectra[g]:
                continue
            sel = [c in ROTORCRAFT for c in d.classes]
            if not any(sel):
                continue
            spec = np.asarray(d.spectra[g])[np.asarray(sel)].mean(0)
            ax.semilogy(d.freqs[1:], spec[1:], label=d.name, lw=2.2 if d.name.startswith("dev") else 1.0)
        ax.set_title(f"{g} residual power (rotorcraft windows)")
        ax.set_xlabel("Hz")
    axes[0].set_ylabel("power per bin (standardised units^2)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    paths.append(str(out / "residual-study-spectra.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for fmt, marker in (("bin", "o"), ("tlog", "s"), ("ulg", "^")):
        rows = [r for r in real_rows if r.get("format") == fmt and r.get("evidence")]
        if rows:
            ax.scatter([r["attitude_hz"] for r in rows], [r["median_loss"] for r in rows], marker=marker, s=50,
                       label=f".{fmt}", c=["tab:red" if r["origin"] == "real" else "tab:gray" for r in rows])
    ax.set_xscale("log")
    ax.set_xlabel("attitude stream rate (Hz)")
    ax.set_ylabel("median best-class loss of its evidence windows")
    ax.set_title("Flown logs by format and rate (red: real hardware, grey: SITL)")
    ax.legend()
    fig.tight_layout()
    paths.append(str(out / "residual-study-logs.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reallogs", default="../shared/reallogs", help="folder with MANIFEST.csv")
    ap.add_argument("--sitl", default=None, help="folder of SITL .tlog/.bin files with a truth.csv (file,class)")
    ap.add_argument("--per-class", type=int, default=8, help="simulated missions per class")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds per simulated mission")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/img", help="figure folder")
    ap.add_argument("--json", default=None, help="write the numbers here")
    args = ap.parse_args()
    t0 = time.perf_counter()
    clf = mavclass.load_model()
    limit = clf.calibration.residual_limit or {}
    datasets: list[Residuals] = []

    real = Residuals("real")
    manifest = Path(args.reallogs) / "MANIFEST.csv"
    with open(manifest, newline="") as fh:
        for row in csv.DictReader(fh):
            if row["flight"] == "yes":
                log_windows(clf, Path(args.reallogs) / row["file"], row["class"], real, {"origin": row["origin"]})
    by_origin: dict[str, Residuals] = {}
    for origin in ("real", "SITL"):
        by_origin[origin] = Residuals(f"dev set {origin} logs")
    k = 0
    for row in real.rows:
        n = row.get("evidence", 0)
        d = by_origin.get(row["origin"])
        for _ in range(n):
            if d is not None:
                d.loss.append(real.loss[k])
                d.classes.append(real.classes[k])
                for g in GROUPS:
                    d.group_loss[g].append(real.group_loss[g][k])
                    d.spectra[g].append(real.spectra[g][k])
            k += 1
    for d in by_origin.values():
        d.freqs = getattr(real, "freqs", None)  # type: ignore[attr-defined]
    for origin, d in by_origin.items():
        d.rows = [r for r in real.rows if r["origin"] == origin]
        datasets.append(d)
    print(f"dev set read: {len(real.loss)} evidence windows ({time.perf_counter() - t0:.0f} s)", flush=True)

    if args.sitl:
        sitl = Residuals("SITL folder")
        truth = Path(args.sitl) / "truth.csv"
        with open(truth, newline="") as fh:
            for row in csv.DictReader(fh):
                p = Path(args.sitl) / row["file"]
                if p.exists():
                    log_windows(clf, p, row["class"], sitl, {"origin": "SITL"})
        datasets.append(sitl)

    from mavclass.training.sources import simulate

    batches = simulate("missions", args.per_class, args.seconds, 100.0, args.seed + 4_444_444, clf.class_names,
                       start="beginning")
    datasets.append(simulated(clf, batches, "sim default world", None, args.seed + 1))
    for name, ranges in autopilot_parts().items():
        datasets.append(simulated(clf, batches, f"sim {name}", ranges, args.seed + 1))
        print(f"{name}: {len(datasets[-1].loss)} windows ({time.perf_counter() - t0:.0f} s)", flush=True)

    sums: dict = {}
    for d in datasets:
        if not d.loss:
            continue
        for scope, classes in (("rotorcraft", ROTORCRAFT), ("fixed-wing", ("fixed-wing",))):
            s = summary(d, limit, classes)
            if s.get("windows"):
                sums[f"{d.name} [{scope}]"] = s
    for k, s in sums.items():
        sf, aa = s["specific force: mean"], s["angular acceleration: mean"]
        print(f"{k:46s} n={s['windows']:4d} median {s['median_loss']:.3f} p90 {s['p90_loss']:.3f} "
              f"over limit {100 * s['over_limit_share']:5.1f}%  SF {sf:.3f} AA {aa:.3f}")
        for g in GROUPS:
            print(f"{'':48s}{g:22s} " + "  ".join(f"{b} {v:.3f}" for b, v in s[f"{g}: bands"].items()))
    rows = [r for d in datasets for r in d.rows]
    for r in rows:
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    figs = figures(datasets, {k: v for k, v in sums.items() if "[rotorcraft]" in k}, Path(args.out), rows)
    print("wrote", ", ".join(figs), f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps({"summaries": sums, "logs": rows, "limits": limit}, indent=1))


if __name__ == "__main__":
    main()
