"""How well can quadcopter and helicopter be told apart on closed-loop missions at all?

The field model confuses the two rotorcraft on ``missions`` windows. This
script measures why, with tests that know the physics exactly instead of
learning it. Both rotorcraft share the equations of motion; in the body frame
their thrust acts along z only, so the body x/y specific force is pure drag:

    f_bx = -(k_v / m) (v_bx - w_bx),   f_by = -(k_v / m) (v_by - w_by)

with k_v / m = 1.0 /s for the quadcopter and 0.33 /s for the helicopter, and
``w`` the wind. The autopilot cancels everything else (inertia, angular drag,
gyroscopic terms) in its rate loop. For each window the test picks the class
whose drag law leaves the smaller residual (informative windows only, as
judged by :mod:`mavclass.telemetry.motion`; samples parked on the ground are left out of
the residual, since the ground holds the vehicle there), with the wind

- ``true``: the simulator's own wind at every sample (an oracle no observer has),
- ``zero``: assumed calm,
- ``constant``: one horizontal wind per window and class, fitted by least squares,
- ``poly3``: a cubic in time per window and class (gusts), fitted the same way.

``--twins`` flies twin flights: the same missions (the quadcopter's envelope) with both
rotorcraft, in calm air, or in gusts with the helicopter's wind 3x the quadcopter's
(equal drag force on a vehicle at rest in the air, since k_v/m differs by 3). It
reports how many informative windows the two fly alike, within the motion floor of
:mod:`mavclass.telemetry.motion`, and how often the shipped model gives both twins one label
(then one of them is wrong whatever the label).

With randomised airframes (the ``missions`` family's default since issue 13, ``--airframes
random``) every flight is its own vehicle: the drag-law table (one k_v/m per class) is then
not defined and is skipped; twin flights fly the same missions in the same (unscaled) air
with a drawn quadcopter and a drawn helicopter (tail rotor, roll trim, lags). ``--airframes
reference`` gives the paper constants and the original tables.

``--learned`` also trains a small 1-D CNN on whole telemetry windows
(supervised, not the PIRNN) as a rough ceiling for any window classifier.
States and derivatives here are the simulator's (analytic); the learned
ceiling uses the telemetry path (estimated derivatives, 25 Hz).

Usage: ``python scripts/identifiability.py --per-class 150 --seed 1 [--learned]``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mavclass.model.features import _rotation_body_to_ned  # noqa: E402
from mavclass.telemetry.motion import RATE_SCALE, SPEED_SCALE, is_informative  # noqa: E402
from sim.airframes import get_airframe  # noqa: E402
from sim.scenarios.missions import WIND_LIMITS, fly_missions  # noqa: E402

ROTORCRAFT = ("quadcopter", "helicopter")
GRAVITY = np.array([0.0, 0.0, 9.81])


def drag_residual(states: np.ndarray, derivs: np.ndarray, kappa: float, wind: str,
                  true_wind: np.ndarray) -> np.ndarray:
    """Mean squared body-x/y drag residual per window (N,) for drag/mass ``kappa``.

    Samples of a vehicle parked on the ground (all analytic derivatives exactly 0: the
    ground, not drag, holds it) are left out; a window with none in the air gives NaN.
    """
    rot = _rotation_body_to_ned(states[..., 6], states[..., 7], states[..., 8])  # (N, T, 3, 3)
    force = np.einsum("ntji,ntj->nti", rot, derivs[..., 3:6] - GRAVITY)[..., :2]
    flying = np.any(derivs != 0.0, axis=-1)  # (N, T)
    n, t = states.shape[:2]
    count = flying.sum(-1)
    if wind == "true":
        rel = states[..., 3:6] - true_wind
        sq = ((force + kappa * np.einsum("ntji,ntj->nti", rot, rel)[..., :2]) ** 2).sum(-1)
        with np.errstate(invalid="ignore"):
            return np.where(flying, sq, 0.0).sum(-1) / np.where(count > 0, count, np.nan)
    vel_b = np.einsum("ntji,ntj->nti", rot, states[..., 3:6])[..., :2]
    y = np.where(flying[..., None], force + kappa * vel_b, 0.0).reshape(n, -1)  # what the wind term must explain
    order = {"zero": -1, "constant": 0, "poly3": 3}[wind]
    out = np.full(n, np.nan)
    if order < 0:
        ok = count > 0
        out[ok] = (y[ok] ** 2).sum(-1) / count[ok]
        return out
    basis = np.polynomial.legendre.legvander(np.linspace(-1.0, 1.0, t), order)  # (T, K)
    # horizontal NED wind sum_k basis_k c_k seen in the body x/y axes: rot[:, :2, :2]^T
    proj = rot[..., :2, :2].transpose(0, 1, 3, 2) * flying[..., None, None]  # (N, T, 2 body, 2 ned)
    design = kappa * np.einsum("ntbe,tk->ntbke", proj, basis).reshape(n, t * 2, -1)
    for i in np.flatnonzero(count > 0):
        coef, *_ = np.linalg.lstsq(design[i], y[i], rcond=None)
        out[i] = ((y[i] - design[i] @ coef) ** 2).sum() / count[i]
    return out


def physics_table(per_class: int, seed: int, seconds: float, rate: float) -> None:
    """Drag-law tests on the reference airframes (one k_v/m per class)."""
    kappa = {}
    flights = {}
    for k, name in enumerate(ROTORCRAFT):
        p = get_airframe(name).params
        kappa[name] = p.k_drag_linear / p.m
        flights[name] = fly_missions(name, per_class, seconds, rate, np.random.default_rng(seed * 10 + k),
                                     airframes="reference")
    click.echo(f"missions, {per_class} flights per rotorcraft, {seconds:g}-s windows at {rate:g} Hz, "
               f"seed {seed} (data seeds {seed * 10}, {seed * 10 + 1}); drag/mass "
               + ", ".join(f"{n} {kappa[n]:.3f}/s" for n in ROTORCRAFT))
    informative = {n: is_informative(f.batch.states, f.batch.derivatives) for n, f in flights.items()}
    click.echo("informative windows (motion score >= 1; the rest are parked and left out): "
               + ", ".join(f"{n} {int(m.sum())} of {len(m)}" for n, m in informative.items()))
    click.echo(f"{'wind assumed':<14s}" + "".join(f"{n:>12s}" for n in ROTORCRAFT) + f"{'both':>8s}")
    for wind in ("true", "zero", "constant", "poly3"):
        accs = []
        for truth in ROTORCRAFT:
            fl = flights[truth]
            res = {c: drag_residual(fl.batch.states, fl.batch.derivatives, kappa[c], wind, fl.wind)
                   for c in ROTORCRAFT}
            pred = np.where(res["quadcopter"] < res["helicopter"], "quadcopter", "helicopter")
            judged = informative[truth] & np.isfinite(res["quadcopter"])
            accs.append(float(np.mean((pred == truth)[judged])))
        click.echo(f"{wind:<14s}" + "".join(f"{a:>11.1%} " for a in accs) + f"{np.mean(accs):>7.1%}")


# Twins: windows that differ by less than these everywhere (velocity and rate: the motion floor
# below which mavclass.telemetry.motion calls a window static; position relative to the window start).
TWIN_POSITION = 0.05  # m
TWIN_ATTITUDE = 0.01  # rad
SPEED_BINS = (0.0, 0.1, 0.3, 1.0, np.inf)  # largest horizontal ground speed in the window, m/s


def twin_flights(per_class: int, seconds: float, seed: int, gusty: bool, airframes: str = "random",
                 dt: float = 0.01) -> dict:
    """Both rotorcraft on the same missions from the ground. Reference airframes: in gusts the
    helicopter's wind is scaled by the drag-per-mass ratio, so a vehicle hovering in the air feels
    the same drag force. Randomised airframes: the same air for both (drag per mass is drawn)."""
    q, h = (get_airframe(n).params for n in ROTORCRAFT)
    ratio = (q.k_drag_linear / q.m) / (h.k_drag_linear / h.m) if airframes == "reference" else 1.0
    return {name: fly_missions(name, per_class, seconds, 25.0, np.random.default_rng(seed), wind=gusty,
                               start="beginning", missions_of="quadcopter", wind_scale=scale, airframes=airframes,
                               dt=dt)
            for name, scale in zip(ROTORCRAFT, (1.0, ratio), strict=True)}


def _cut(x: np.ndarray, size: int, hop: int) -> np.ndarray:
    """(N, T, D) -> (N * K, size, D): windows of ``size`` samples every ``hop``."""
    starts = range(0, x.shape[1] - size + 1, hop)
    return np.stack([x[:, s : s + size] for s in starts], axis=1).reshape(-1, size, x.shape[-1])


def twin_windows(flights: dict, window_s: float, rate: float = 25.0) -> dict[str, np.ndarray]:
    """Per window of the twin flights: informative (both), twins (alike everywhere), largest horizontal speed."""
    size, hop = int(round(window_s * rate)), int(round(window_s * rate / 2))
    sq, sh = (_cut(flights[n].batch.states, size, hop) for n in ROTORCRAFT)
    dq, dh = (_cut(flights[n].batch.derivatives, size, hop) for n in ROTORCRAFT)
    diff = sq - sh
    pos = np.abs(diff[..., 0:3] - diff[:, :1, 0:3]).max((1, 2))
    att = np.abs(np.angle(np.exp(1j * diff[..., 6:9]))).max((1, 2))
    vel = np.linalg.norm(diff[..., 3:6], axis=-1).max(1)
    rates = np.linalg.norm(diff[..., 9:12], axis=-1).max(1)
    return {
        "informative": is_informative(sq, dq) & is_informative(sh, dh),
        "twins": (pos < TWIN_POSITION) & (att < TWIN_ATTITUDE) & (vel < SPEED_SCALE) & (rates < RATE_SCALE),
        "speed": np.maximum(np.hypot(sq[..., 3], sq[..., 4]).max(1), np.hypot(sh[..., 3], sh[..., 4]).max(1)),
    }


def same_label_share(flights: dict, window_s: float, seed: int) -> tuple[int, float]:
    """Twin telemetry windows (25 Hz, no loss) the shipped model labels alike: (pairs, share)."""
    from mavclass.model.classifier import Classifier
    from mavclass.telemetry.fastpath import windows_from_batch

    clf = Classifier.load(None)
    out = {}
    for name in ROTORCRAFT:
        wb = windows_from_batch(flights[name].batch, rng=np.random.default_rng(seed), seconds=window_s)
        res = clf.classify(wb)
        keys = [(s.split(":")[2], round(float(t), 2)) for s, t in zip(wb.source, wb.t_start, strict=True)]
        out[name] = {k: (lab, inf) for k, lab, inf in zip(keys, res.labels, res.informative, strict=True)}
    pairs = [k for k in out["quadcopter"] if k in out["helicopter"]
             and out["quadcopter"][k][1] and out["helicopter"][k][1]]
    same = sum(out["quadcopter"][k][0] == out["helicopter"][k][0] for k in pairs)
    return len(pairs), same / len(pairs) if pairs else float("nan")


def twin_table(per_class: int, seed: int, window_s: float, flight_s: float = 60.0, airframes: str = "random") -> None:
    click.echo(f"\ntwin flights ({airframes} airframes): {per_class} missions (quadcopter envelope) flown by both "
               f"rotorcraft from the ground, {flight_s:g} s, data seed {seed}; {window_s:g}-s windows every "
               f"{window_s / 2:g} s at 25 Hz")
    click.echo(f"twins: alike within {TWIN_POSITION:g} m, {TWIN_ATTITUDE:g} rad, {SPEED_SCALE:g} m/s and "
               f"{RATE_SCALE:g} rad/s at every sample (the motion floor of mavclass.telemetry.motion)")
    for gusty in (False, True):
        flights = twin_flights(per_class, flight_s, seed, gusty, airframes)
        w = twin_windows(flights, window_s)
        inf = w["informative"]
        share = float(np.mean(w["twins"][inf]))
        air = "calm air" if not gusty else ("gusts, helicopter wind 3x" if airframes == "reference" else "gusts")
        click.echo(f"{air}: {int(inf.sum())} informative window pairs, {share:.1%} twins "
                   f"-> any classifier at most {1 - share / 2:.1%} right on these windows")
        if gusty and airframes == "reference":  # only pairs whose 3x helicopter wind is one the helicopter's own missions draw
            heli = flights["helicopter"]
            max_mean, max_gust = WIND_LIMITS["helicopter"]
            mean = np.hypot(heli.wind_estimate[:, 0], heli.wind_estimate[:, 1])
            gust = (heli.wind[..., :2] - heli.wind_estimate[:, None, :2]).std(1).max(-1)
            plausible = np.repeat((mean <= max_mean) & (gust <= max_gust), len(w["twins"]) // len(mean))
            m = inf & plausible
            click.echo(f"  of them with a helicopter wind inside the helicopter's range (mean <= {max_mean:g} m/s, "
                       f"gust std <= {max_gust:g} m/s): {int(m.sum())} pairs, {np.mean(w['twins'][m]):.1%} twins "
                       f"-> at most {1 - np.mean(w['twins'][m]) / 2:.1%} right")
        for lo, hi in zip(SPEED_BINS[:-1], SPEED_BINS[1:], strict=True):
            m = inf & (w["speed"] > lo) & (w["speed"] <= hi) if lo else inf & (w["speed"] <= hi)
            if m.any():
                click.echo(f"  largest horizontal speed {'<=' if not lo else '>'}{lo if lo else hi:g}"
                           f"{'' if not lo else ('-' + format(hi, 'g') if np.isfinite(hi) else '')} m/s: "
                           f"{int(m.sum()):4d} pairs, {np.mean(w['twins'][m]):6.1%} twins")
        pairs, same = same_label_share(flights, window_s, seed)
        click.echo(f"  shipped model, telemetry path: same label on both twins in {same:.1%} of {pairs} pairs")


def learned_ceiling(per_class: int, seed: int) -> None:
    """A supervised 1-D CNN on whole 10-s telemetry windows (quadcopter vs helicopter)."""
    import torch
    from torch import nn

    from mavclass.model.features import make_inputs_targets
    from mavclass.training.sources import evaluation_windows

    names = ["quadcopter", "fixed-wing", "helicopter"]

    def windows(n: int, s: int) -> tuple[np.ndarray, np.ndarray]:
        lw = evaluation_windows("missions", n, s, "estimated", 10.0, names)
        keep = lw.labels != names.index("fixed-wing")
        x, y = make_inputs_targets(lw.windows.states[keep], lw.windows.derivatives[keep], "body-v1")
        z = np.nan_to_num(np.concatenate([x, y[..., [3, 4, 5, 9, 10, 11]]], -1)).astype(np.float32)
        return z, (lw.labels[keep] == names.index("helicopter")).astype(np.int64)

    t0 = time.time()
    x_tr, y_tr = windows(5 * per_class, seed + 100)
    x_te, y_te = windows(per_class, seed)
    mu, sd = x_tr.reshape(-1, x_tr.shape[-1]).mean(0), x_tr.reshape(-1, x_tr.shape[-1]).std(0) + 1e-6

    def prep(x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(((x - mu) / sd).transpose(0, 2, 1).copy())

    torch.manual_seed(seed)
    c = x_tr.shape[-1]
    net = nn.Sequential(nn.Conv1d(c, 64, 5, padding=2), nn.GELU(), nn.Conv1d(64, 64, 5, padding=2, stride=2), nn.GELU(),
                        nn.Conv1d(64, 64, 5, padding=2, stride=2), nn.GELU(), nn.Conv1d(64, 64, 5, padding=2), nn.GELU(),
                        nn.AdaptiveAvgPool1d(1), nn.Flatten(), nn.Linear(64, 2))
    opt = torch.optim.AdamW(net.parameters(), 2e-3, weight_decay=1e-3)
    xt, yt, xe = prep(x_tr), torch.from_numpy(y_tr), prep(x_te)
    for _ in range(40):
        net.train()
        perm = torch.randperm(len(yt))
        for i in range(0, len(perm), 64):
            b = perm[i : i + 64]
            loss = nn.functional.cross_entropy(net(xt[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()
    with torch.no_grad():
        train_acc = float((net(xt).argmax(1).numpy() == y_tr).mean())
        test_acc = float((net(xe).argmax(1).numpy() == y_te).mean())
    click.echo(f"learned ceiling (1-D CNN, {len(y_tr)} training windows of seed {seed + 100}, "
               f"{len(y_te)} test windows of seed {seed}): train {train_acc:.1%}, test {test_acc:.1%} "
               f"({time.time() - t0:.0f} s)")


@click.command()
@click.option("--per-class", default=150, show_default=True, type=click.IntRange(10), help="Flights per rotorcraft.")
@click.option("--seed", default=1, show_default=True, type=int)
@click.option("--seconds", default=10.0, show_default=True, type=click.FloatRange(1.0), help="Window length.")
@click.option("--rate", default="25", show_default=True, type=click.Choice(["25", "50", "100"]), help="Sample rate, Hz.")
@click.option("--learned/--no-learned", default=False, show_default=True,
              help="Also train the CNN ceiling (a few minutes).")
@click.option("--twins/--no-twins", default=False, show_default=True,
              help="Also fly twin flights (same missions, both rotorcraft) and count the windows they fly alike.")
@click.option("--airframes", default="random", show_default=True, type=click.Choice(["random", "reference"]),
              help="Randomised airframes (the missions family's) or the paper's constants.")
def main(per_class: int, seed: int, seconds: float, rate: str, learned: bool, twins: bool, airframes: str) -> None:
    """Quadcopter vs helicopter on missions: drag-law tests with and without knowing the wind."""
    if airframes == "reference":
        physics_table(per_class, seed, seconds, float(rate))
    else:
        click.echo("randomised airframes: the per-class drag-law table needs --airframes reference (skipped)")
    if twins:
        twin_table(per_class, seed, seconds, airframes=airframes)
    if learned:
        learned_ceiling(per_class, seed)


if __name__ == "__main__":
    main()
