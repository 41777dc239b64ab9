"""``label --plot``: every colour drawn on a flight path, ``rotorcraft`` included, and the shading of
windows without motion are in the legend (issue 22 item 14)."""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.colors import to_rgba

from mavclass.labelling import report as report_module
from mavclass.labelling.fleet import label_logs

LOGS = Path(__file__).resolve().parents[1] / "logs"


@pytest.mark.skipif(not (LOGS / "three-vehicles-spoof.tlog").exists(), reason="sample logs not generated")
def test_every_path_colour_and_the_shading_are_in_the_legend(monkeypatch, tmp_path):
    rep = label_logs([LOGS / "three-vehicles-spoof.tlog"], keep_path=True)
    assert "rotorcraft" in {lab for veh in rep.paths for lab in veh["label"]}  # a colour once missing
    figures = []
    monkeypatch.setattr(report_module, "save_figure_atomic", lambda fig, path, **kw: figures.append(fig))
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "close", lambda fig=None: None)  # kept open to be read
    report_module.plot_report(rep, tmp_path / "p.png")
    (fig,) = figures
    legend = fig.legends[0]
    names = [t.get_text() for t in legend.get_texts()]
    assert "rotorcraft" in names and "window without motion (shaded)" in names
    colours = {to_rgba(h.get_color()) for h in legend.legend_handles if hasattr(h, "get_color")}
    path_axes = fig.axes[0::2]
    drawn = {to_rgba(line.get_color()) for ax in path_axes for line in ax.get_lines()}
    assert drawn <= colours, "a path colour the legend does not name"
