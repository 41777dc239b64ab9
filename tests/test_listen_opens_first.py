"""``listen`` binds its port and says it is waiting before it loads the model (issue 22 item 13):
packets a vehicle sends while the model loads wait in the socket instead of being lost."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli import listen_cmd
from mavclass.cli.main import cli
from mavclass.live.session import free_udp_port

SPOOF_LOG = Path(__file__).resolve().parents[1] / "logs" / "three-vehicles-spoof.tlog"


def _port_is_bound(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def test_the_port_is_open_and_the_waiting_line_said_before_the_model_loads(monkeypatch):
    port = free_udp_port()
    seen = {}
    real = listen_cmd.load_classifier

    def watching_load(model, threads=1):
        seen["bound"] = _port_is_bound(port)
        return real(model, threads)

    monkeypatch.setattr(listen_cmd, "load_classifier", watching_load)
    res = CliRunner().invoke(cli, ["listen", f"udpin:127.0.0.1:{port}", "--json", "--duration", "1"])
    assert res.exit_code == 0, res.output
    assert seen == {"bound": True}, "the model was loaded before the port was open"
    assert f"waiting for telemetry on udpin:127.0.0.1:{port}" in res.stderr


@pytest.mark.skipif(not SPOOF_LOG.exists(), reason="sample logs not generated")
def test_packets_sent_while_the_model_loads_are_kept():
    from mavclass.live.replay import replay_tlog

    port = free_udp_port()
    code = "from mavclass.cli.main import cli; cli()"
    proc = subprocess.Popen([sys.executable, "-c", code, "listen", f"udpin:127.0.0.1:{port}", "--json",
                             "--duration", "8"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()
        assert "waiting for telemetry" in first, first
        replay_tlog(str(SPOOF_LOG), "127.0.0.1", port, speed=0.0)  # at once: the model is still loading
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    assert sorted({json.loads(line)["system_id"] for line in out.splitlines()}) == [1, 2, 3]
