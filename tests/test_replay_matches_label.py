"""One answer from one log: ``label FILE`` and ``listen --replay FILE`` give each vehicle the same final
verdict, because the live evidence is cut on label's grid (mavclass.live.evidence), not at the refresh pace."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

LOGS = Path(__file__).resolve().parents[1] / "logs"
SAMPLES = [LOGS / "three-vehicles-spoof.tlog", LOGS / "fixed-wing.tlog"]


def test_the_live_evidence_grid_is_labels_grid():
    from mavclass.labelling.fleet import DEFAULT_HOP
    from mavclass.live.evidence import EVIDENCE_HOP

    assert EVIDENCE_HOP == DEFAULT_HOP


@pytest.mark.parametrize("log", SAMPLES, ids=lambda p: p.name)
def test_replay_and_label_give_the_same_final_verdict(log):
    if not log.exists():
        pytest.skip("sample logs not generated")
    from mavclass.cli.listen_cmd import load_classifier
    from mavclass.labelling.fleet import label_file
    from mavclass.live.session import ListenConfig, run_listen

    rows = {r["system_id"]: r for r in label_file(log).rows}
    last = {}
    # far faster than real time: the old per-refresh evidence averaged a window every 25 s of flight here
    cfg = ListenConfig(replay=str(log), speed=50.0, table=False, request_streams=False, say=lambda text: None)
    run_listen(cfg, load_classifier(None), stdout=io.StringIO(), on_status=lambda st: last.__setitem__(st.system_id, st))
    assert sorted(last) == sorted(rows)
    for sysid, row in rows.items():
        st = last[sysid]
        assert (st.flight_label, round(st.flight_confidence, 2)) == (row["label"], round(row["confidence"], 2)), sysid
        assert st.flight_windows == row["evidence"], sysid  # the same windows, each counted once
        for c, p in st.flight_probabilities.items():
            assert p == pytest.approx(row[f"p_{c}"], abs=1e-4), (sysid, c)
