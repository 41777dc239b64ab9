"""Residual centring: remove what an unknown, window-constant wind does to the specific force.

A rotorcraft's horizontal body-frame specific force is -(k_v/m) R^T (v - wind):
a per-class slope against the air-relative velocity. The wind is unknown, so
a per-sample prediction f(x, c) cannot know the shift (k_v/m) R^T wind; but in
the NED frame that shift is (nearly) constant over a window (the mean wind).
With ``centring = "ned-window"`` the specific-force residuals of a window
(targets 3-5, predicted minus observed, in physical units) are rotated to NED
with each sample's R, their window mean is subtracted, and the centred
residual is rotated back to the body frame and standardised again before it
is squared. Any constant NED offset (the mean wind times the drag slope, of
whatever class) then costs nothing, while the wrong class still leaves a
residual that varies with the velocity. Angular-acceleration residuals are
left as they are.

Training (over groups of chunks spread across one window) and classification
(over the window's sampled points) call the same :func:`centre_residuals`;
the model file records the choice. The squared norm of the centred residual
is unchanged by a yaw rotation of the whole window, so invariance holds.
"""

from __future__ import annotations

import torch

CENTRINGS = ("none", "ned-window", "ned-window-h")
FORCE = slice(3, 6)


def centre_residuals(res: torch.Tensor, rot: torch.Tensor, target_std: torch.Tensor,
                     valid: torch.Tensor | None = None, horizontal: bool = False) -> torch.Tensor:
    """Standardised residuals (W, P, [C,] 12) with the window-mean NED specific-force residual removed.

    ``res`` = (prediction - target) in standardised units (standard normaliser),
    ``rot`` (W, P, 3, 3) body-to-NED rotations of the samples, ``target_std``
    (12,), ``valid`` (W, P) bool (invalid samples are left out of the mean).
    The point axis is 1; an optional class axis sits between points and targets.
    """
    sd = target_std[FORCE].to(res.dtype)
    rot = rot.to(res.dtype)
    has_cls = res.dim() == 4
    f_body = res[..., FORCE] * sd  # physical units
    r = rot.unsqueeze(2) if has_cls else rot  # (W, P, [1,] 3, 3)
    f_ned = (r @ f_body.unsqueeze(-1)).squeeze(-1)
    if valid is None:
        mean = f_ned.mean(1, keepdim=True)
    else:
        m = valid.to(res.dtype)
        m = m[:, :, None, None] if has_cls else m[:, :, None]
        mean = (f_ned * m).sum(1, keepdim=True) / m.sum(1, keepdim=True).clamp_min(1.0)
    if horizontal:  # the mean wind is horizontal: keep the vertical mean residual
        mean = torch.cat([mean[..., :2], torch.zeros_like(mean[..., 2:])], dim=-1)
    centred = f_ned - mean
    back = (r.transpose(-1, -2) @ centred.unsqueeze(-1)).squeeze(-1) / sd
    return torch.cat([res[..., :3], back, res[..., 6:]], dim=-1)
