"""``sim --to udpin:...`` says that a udpin link waits for a peer, and that nothing was sent when none
wrote to it, instead of "sent 458 packets" (issue 22 item 12)."""

from __future__ import annotations

from types import SimpleNamespace

from click.testing import CliRunner

from mavclass.cli.main import cli
from sim.mavlink.run import sent_line


def _free_port() -> int:
    from mavclass.live.session import free_udp_port

    return free_udp_port()


def test_sim_to_udpin_without_a_peer_says_nothing_was_sent():
    port = _free_port()
    res = CliRunner().invoke(cli, ["sim", "--to", f"udpin:127.0.0.1:{port}", "--vehicles", "quadcopter:1",
                                   "--duration", "2", "--speed", "0"])
    assert res.exit_code == 0, res.output
    assert "waits for a peer" in res.output
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("sent nothing: no peer ever wrote to") and "udpout:HOST:PORT" in last


def test_the_sent_line_names_the_peer_when_one_wrote():
    stats = SimpleNamespace(packets=458, bytes=20000, sim_seconds=2.0, wall_seconds=0.5, behind=0.0)
    server = SimpleNamespace(udp_server=True, last_address=("127.0.0.1", 40000))
    assert sent_line(stats, 1, "udpin:0.0.0.0:14550", server).endswith("to the peer 127.0.0.1:40000")
    out = SimpleNamespace()  # udpout: and the rest send without a peer
    assert sent_line(stats, 1, "udpout:127.0.0.1:14550", out).startswith("sent 458 packets")
