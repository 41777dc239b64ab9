"""The ranking term (training.rank_loss): a hinge on the classifier's own per-class window losses."""

import pytest
import torch
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.model.network import PIRNN
from mavclass.model.training import rank_loss

torch.set_num_threads(1)


class FixedNet:
    """forward_all_classes gives per-class constant predictions: class c predicts pred[c] everywhere."""

    def __init__(self, pred: list[float]):
        self.pred = torch.tensor(pred)

    def forward_all_classes(self, x):
        g, p = x.shape[:2]
        return self.pred[None, None, :, None].expand(g, p, len(self.pred), 12)


def test_hinge_is_zero_past_the_margin_and_linear_inside_it():
    y = torch.zeros(2, 5, 12)
    x = torch.zeros(2, 5, 4)
    w = torch.ones(12)
    # losses per class = pred^2: class 0 -> 0.01, class 1 -> 0.25, class 2 -> 0.04
    net = FixedNet([0.1, 0.5, 0.2])
    labels = torch.tensor([0, 2])
    # window 0 (true 0): relu(0.01-0.25+0.05)=0, relu(0.01-0.04+0.05)=0.02 -> 0.01
    # window 1 (true 2): relu(0.04-0.01+0.05)=0.08, relu(0.04-0.25+0.05)=0 -> 0.04
    assert float(rank_loss(net, x, y, labels, w, 0.05)) == pytest.approx((0.01 + 0.04) / 2)
    assert float(rank_loss(net, x, y, torch.tensor([0, 0]), w, 0.0)) == 0.0


def test_a_gradient_step_on_the_ranking_term_widens_the_gap():
    torch.manual_seed(0)
    net = PIRNN(7, 3, 12, hidden=16)
    x = torch.randn(8, 16, 7)
    y = torch.randn(8, 16, 12)
    labels = torch.tensor([0, 1, 2, 0, 1, 2, 0, 1])
    w = torch.ones(12)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    with torch.no_grad():
        before = float(rank_loss(net, x, y, labels, w, 0.5))
    for _ in range(50):
        opt.zero_grad()
        rank_loss(net, x, y, labels, w, 0.5).backward()
        opt.step()
    with torch.no_grad():
        assert float(rank_loss(net, x, y, labels, w, 0.5)) < 0.5 * before


def test_train_with_the_ranking_term_records_it(tmp_path):
    from mavclass.model.modelfile import load_model

    model = tmp_path / "ranked.pt"
    res = CliRunner().invoke(cli, ["train", "--family", "paper", "--per-class", "12", "--rate", "20", "--window", "3",
                                   "--epochs", "2", "--seed", "2", "--rank-weight", "1", "--rank-margin", "0.1",
                                   "--lr", "1e-3", "-o", str(model), "--no-progress"])
    assert res.exit_code == 0, res.output
    recipe = load_model(model).training["recipe"]
    assert recipe["rank_weight"] == 1.0 and recipe["rank_margin"] == 0.1 and recipe["lr"] == 1e-3
    res = CliRunner().invoke(cli, ["train", "--family", "paper", "--per-class", "4", "--rate", "20", "--window", "3",
                                   "--epochs", "1", "--rank-weight", "1", "--centring", "ned-window",
                                   "-o", str(tmp_path / "x.pt"), "--no-progress"])
    assert res.exit_code != 0 and "ranking term" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "x.pt").exists()
