"""Residual centring (ned-window): a constant NED specific-force offset (mean wind) costs nothing."""

import numpy as np
import pytest
import torch

from mavclass.model.classifier import Classifier
from mavclass.model.features import _rotation_body_to_ned, get_feature_set
from mavclass.model.losses import centre_residuals
from mavclass.model.modelfile import ModelBundle, ModelFileError, Normaliser, load_model, save_model
from mavclass.model.network import PIRNN
from mavclass.model.recipes import get_recipe
from mavclass.model.sources import analytic_windows, simulate
from mavclass.model.training import Sequences, train_network
from mavclass.windowbatch import WindowBatch

torch.set_num_threads(1)
NAMES = ["quadcopter", "fixed-wing", "helicopter"]


def _rotations(rng, w, p):
    ang = rng.uniform(-0.6, 0.6, (w, p, 3))
    ang[..., 2] = rng.uniform(-np.pi, np.pi, (w, 1)) + np.cumsum(rng.normal(0, 0.2, (w, p)), 1)
    return torch.from_numpy(_rotation_body_to_ned(ang[..., 0], ang[..., 1], ang[..., 2])).float()


def test_constant_ned_offset_is_removed_and_velocity_residual_is_not():
    rng = np.random.default_rng(0)
    rot = _rotations(rng, 4, 30)
    sd = torch.rand(12) + 0.5
    offset = torch.tensor([2.0, -1.0, 0.5])  # NED, the same at every sample of a window
    res = torch.zeros(4, 30, 12)
    res[..., 3:6] = (rot.transpose(-1, -2) @ offset).div(sd[3:6])  # body frame, standardised
    res[..., 9:12] = 0.7
    out = centre_residuals(res, rot, sd)
    assert out[..., 3:6].abs().max() < 1e-5
    torch.testing.assert_close(out[..., 9:12], res[..., 9:12])  # angular accelerations untouched
    # in the body frame the same offset is not constant: body-frame centring would leave a residual
    assert (res[..., 3:6] - res[..., 3:6].mean(1, keepdim=True)).abs().max() > 0.1
    # a residual that varies with time (a wrong drag slope) survives
    varying = torch.zeros(4, 30, 12)
    varying[..., 3] = torch.linspace(-1, 1, 30)
    assert centre_residuals(varying, rot, sd)[..., 3:6].pow(2).mean() > 0.1
    # with a class axis, and with invalid points left out of the mean
    res_c = res.unsqueeze(2).expand(-1, -1, 3, -1).clone()
    valid = torch.ones(4, 30, dtype=torch.bool)
    valid[:, :5] = False
    res_c[:, :5] = 100.0  # garbage at the invalid points must not shift the mean
    out_c = centre_residuals(res_c, rot, sd, valid)
    assert out_c[:, 5:, :, 3:6].abs().max() < 1e-4


def _bundle(centring: str) -> ModelBundle:
    torch.manual_seed(0)
    fs = get_feature_set("body-v1")
    norm = Normaliser(torch.zeros(fs.n_inputs), torch.ones(fs.n_inputs), torch.zeros(12), torch.rand(12) + 0.5)
    return ModelBundle(PIRNN(fs.n_inputs, 3), norm, torch.ones(12), NAMES, fs.key, 4.0, 20.0, max_points=0,
                       centring=centring)


def _windows():
    flights = simulate("missions", 2, 4.0, 20.0, 3, NAMES)
    return analytic_windows(flights, NAMES).windows


def _with_wind_shift(wb: WindowBatch, shift_ned) -> WindowBatch:
    de = wb.derivatives.copy()
    de[..., 3:6] += np.asarray(shift_ned)  # a constant NED acceleration offset, as a mean wind gives
    return WindowBatch(wb.states, de, wb.rate)


def test_classifier_losses_ignore_a_constant_wind_shift_only_when_centring():
    wb = _windows()
    shifted = _with_wind_shift(wb, [1.5, -0.8, 0.0])
    cen = Classifier(_bundle("ned-window"), threads=1)
    plain = Classifier(_bundle("none"), threads=1)
    np.testing.assert_allclose(cen.classify(shifted).losses, cen.classify(wb).losses, rtol=1e-3, atol=1e-5)
    assert not np.allclose(plain.classify(shifted).losses, plain.classify(wb).losses, rtol=1e-2)
    # and centring changes the losses of the unshifted windows too (it is applied, not a no-op)
    assert not np.allclose(cen.classify(wb).losses, plain.classify(wb).losses, rtol=1e-3)


def test_centred_losses_are_yaw_invariant():
    wb = _windows()
    yaw = 1.1
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    st, de = wb.states.copy(), wb.derivatives.copy()
    for sl in (slice(0, 3), slice(3, 6)):
        st[..., sl] = wb.states[..., sl] @ rz.T
        de[..., sl] = wb.derivatives[..., sl] @ rz.T
    st[..., 8] += yaw
    cen = Classifier(_bundle("ned-window"), threads=1)
    np.testing.assert_allclose(cen.classify(WindowBatch(st, de, wb.rate)).losses, cen.classify(wb).losses,
                               rtol=1e-3, atol=1e-5)


def test_centring_travels_in_the_model_file(tmp_path):
    path = save_model(_bundle("ned-window"), tmp_path / "c.pt")
    assert load_model(path).centring == "ned-window"
    assert torch.load(path, weights_only=True)["format_version"] == 2
    old = save_model(_bundle("none"), tmp_path / "old.pt")
    payload = torch.load(old, weights_only=True)
    assert payload["format_version"] == 1  # files without centring stay readable by older versions
    import json

    meta = json.loads(payload["metadata"])
    meta.pop("centring")  # a file written before centring existed
    payload["metadata"] = json.dumps(meta)
    torch.save(payload, tmp_path / "older.pt")
    assert load_model(tmp_path / "older.pt").centring == "none"
    meta["centring"] = "ned-window"
    payload["metadata"] = json.dumps(meta)
    torch.save(payload, tmp_path / "v1-centred.pt")
    with pytest.raises(ModelFileError, match="version 1 cannot"):
        load_model(tmp_path / "v1-centred.pt")
    meta["centring"] = "sideways"
    payload["metadata"] = json.dumps(meta)
    payload["format_version"] = 2
    torch.save(payload, tmp_path / "unknown.pt")
    with pytest.raises(ModelFileError, match="unknown residual centring 'sideways'"):
        load_model(tmp_path / "unknown.pt")


def test_training_with_centring_records_it_and_learns():
    flights = simulate("missions", 6, 4.0, 20.0, 1, NAMES)
    lw = analytic_windows(flights, NAMES)
    seqs = Sequences.from_states(lw.windows.states, lw.windows.derivatives, lw.labels, 20.0, "body-v1",
                                 with_rotations=True)
    recipe = get_recipe("default").with_(batch_samples=256, epochs=40, targets="dynamic", lr=5e-3,
                                         centring="ned-window", validate_every=10.0)
    bundle, hist = train_network(seqs, seqs, recipe, NAMES, 4.0, 0, progress=False, threads=1)
    assert bundle.centring == "ned-window"
    assert hist.train_loss[-1] < 0.7 * hist.train_loss[0]
    plain = Sequences.from_states(lw.windows.states, lw.windows.derivatives, lw.labels, 20.0, "body-v1")
    with pytest.raises(ValueError, match="with_rotations"):
        train_network(plain, None, recipe, NAMES, 4.0, 0, progress=False, threads=1)
