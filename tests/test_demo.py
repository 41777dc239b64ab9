"""``mavclass demo``: simulator and listener on 127.0.0.1 with the shipped model, no setup."""

from __future__ import annotations

import re

from click.testing import CliRunner

from mavclass.cli.main import cli

ROTORCRAFT_KINDS = ("quadcopter", "helicopter")


def test_demo_shows_every_vehicle_labelled_and_the_spoofer_flagged():
    # 4 s at 3x real time: 12 s of flight (streamed as fast as the machine flies it, up to 3x), so the
    # 10 s windows fill and every vehicle gets labels; the demo ends after the last packet
    res = CliRunner().invoke(cli, ["demo", "--duration", "4", "--speed", "3", "--seed", "1"],
                             env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    out = res.output
    assert "mavclass demo (udp 127.0.0.1:" in out
    kinds = re.findall(r"sim: sysid (\d+)\s+(\S+)\s+declares (MAV_TYPE_\w+)", out)
    assert len(kinds) == 4
    declared_of = {"MAV_TYPE_QUADROTOR": "quadcopter", "MAV_TYPE_FIXED_WING": "fixed-wing",
                   "MAV_TYPE_HELICOPTER": "helicopter"}
    spoofers = {int(s) for s, kind, decl in kinds if declared_of.get(decl) != kind}
    assert len(spoofers) == 1
    final = out[out.rindex("mavclass demo (udp"):]  # the last table drawn
    # rows: "  sys  comp  declared  observed  p ...": cells are apart by two or more spaces
    rows = {int(m.group(1)): m.group(0) for m in re.finditer(r"(?m)^\s+(\d+)\s+1\s{2,}\S[^\n]*", final)}
    assert sorted(rows) == [1, 2, 3, 4], final
    problems = []
    for sysid, kind, _ in kinds:
        row = rows[int(sysid)]
        observed = re.split(r"\s{2,}", row.strip())[3]
        # a multirotor or helicopter may be the unresolved rotorcraft verdict, never the wrong class
        accepted = (f"{kind} ", "rotorcraft ") if kind in ROTORCRAFT_KINDS else (f"{kind} ",)
        if "filling" in row or not observed.startswith(accepted):
            problems.append(f"vehicle {sysid} ({kind}): {row}")
        if ("MISMATCH" in row) is not (int(sysid) in spoofers):
            problems.append(f"vehicle {sysid} flag wrong: {row}")
    assert not problems, "\n".join(problems)


# two quadcopters (one batch: a third of the flying of the full demo), 3 s of flight: vehicles are
# listed as soon as their packets are accepted, rejected packets are counted in the footer
SIGNED_DEMO = ["demo", "--duration", "1", "--speed", "3", "--seed", "1", "--vehicles", "quadcopter:1",
               "--spoof", "quadcopter", "--signing-key", "demo passphrase"]


def _final_table(out: str) -> tuple[set[int], str]:
    final = out[out.rindex("mavclass demo (udp"):]
    rows = {int(m.group(1)) for m in re.finditer(r"(?m)^\s+(\d+)\s+1\s{2,}\S", final)}
    return rows, final.strip().splitlines()[-1]


def test_demo_with_a_signing_key_signs_and_verifies_end_to_end():
    """The simulator signs, the listener accepts only signed packets: every vehicle still shows up."""
    res = CliRunner().invoke(cli, SIGNED_DEMO, env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    rows, footer = _final_table(res.output)
    assert rows == {1, 2} and footer.startswith("2 vehicle(s)") and "bad packets 0" in footer, res.output


def test_demo_signing_is_really_checked(monkeypatch):
    """An unsigned simulator against the signing listener: nothing is accepted (so the test above can fail)."""
    from mavclass.telemetry import signing

    monkeypatch.setattr(signing, "SigningSink", lambda sink, key, also=(): sink)  # the sim side forgets to sign
    res = CliRunner().invoke(cli, SIGNED_DEMO, env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert "sim: sysid 2" in res.output, "the simulator did send"
    rows, footer = _final_table(res.output)
    unsigned = re.search(r"unsigned (\d+)", footer)
    assert not rows and footer.startswith("0 vehicle(s)") and unsigned and int(unsigned.group(1)) > 50, res.output


def test_demo_checks_every_option_before_loading_the_model_or_flying(monkeypatch):
    import socket

    from mavclass.cli import listen_cmd

    def no_model(*args, **kwargs):
        raise AssertionError("the model was loaded before the options were checked")

    monkeypatch.setattr(listen_cmd, "load_classifier", no_model)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        for argv, hint in ((["--port", str(port)], "--port"), (["--vehicles", "quadcopter:0"], "--vehicles"),
                           (["--vehicles", "boat:1"], "--vehicles"), (["--spoof", "boat"], "--spoof"),
                           (["--speed", "0"], "--speed"), (["--duration", "-1"], "--duration")):
            res = CliRunner().invoke(cli, ["demo", *argv])
            assert res.exit_code == 2 and hint in res.output, (argv, res.output)
            assert "Traceback" not in res.output and "sim: sysid" not in res.output, (argv, res.output)
