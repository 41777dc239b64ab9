"""Issue 21 without a browser: the live store's bounds and frames, the server (HTTP, WebSocket,
read-only, dropped pages), escaping, STATUSTEXT on the live link, the report file, the CLI options."""

from __future__ import annotations

import asyncio
import json
import math
import re
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavclass.web.page import json_for_script, render
from mavclass.web.server import WebServer, is_loopback, parse_bind
from mavclass.web.store import HISTORY_POINTS, MAX_LABELS, TRACK_POINTS, LiveStore, Ring, parse_key

REPO = Path(__file__).resolve().parents[1]
CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
MARKUP = "<script>window.__pwned=1</script>"


def _status(sysid: int, label: str | None = "fixed-wing", **extra) -> dict:
    doc = {"time": time.time(), "system_id": sysid, "component_id": 1, "declared": "helicopter", "label": label,
           "confidences": {"quadcopter": 0.0, "fixed-wing": 1.0, "helicopter": 0.0}, "confidence": 1.0,
           "mismatch": True, "reason": "", "t_window_end": 12.0}
    doc.update(extra)
    return doc


def _sample(i: int) -> dict:
    return {"time_ms": 1000.0 + 40 * i, "t": time.time(), "north": float(i), "east": 2.0 * i, "down": -10.0,
            "speed": 5.0, "climb": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.1, "texts": [(1.0, 4, MARKUP)]}


# --- the store --------------------------------------------------------------------------------------


def test_a_ring_stays_bounded_and_keeps_the_whole_flight_thinned():
    ring = Ring(2, 100)
    for i in range(10_000):
        ring.append([i + 1, float(i)])
    rows = ring.rows()
    assert len(rows) <= 100
    assert rows[0, 1] == 0.0 and rows[-1, 1] == 9999.0  # the start and the newest stay
    assert np.all(np.diff(rows[:, 0]) > 0)  # in order
    assert list(ring.since(9990)[:, 1]) == [9990.0 + k for k in range(10)]


def test_the_store_bounds_vehicles_rows_and_label_names():
    store = LiveStore(CLASSES, max_vehicles=3)
    for i in range(2000):
        docs = [_status(s) for s in range(1, 6)]
        store.publish(docs, {(s, 1): _sample(i) for s in range(1, 6)})
        store.add_classification((1, 1), _status(1, label=f"verdict-{i % 200}", reason="odd"))
    assert len(store.vehicles) == 3
    feed = store.vehicles[(1, 1)]
    assert feed.track.n <= TRACK_POINTS and feed.history.n <= HISTORY_POINTS
    assert len(store.labels) <= MAX_LABELS
    doc = store.details((1, 1))
    assert len(doc["track"]["t"]) == feed.track.n and len(doc["history"]["label"]) == feed.history.n


def test_frames_give_new_rows_once_and_drop_vehicles_that_are_gone():
    store = LiveStore(CLASSES)
    store.publish([_status(1), _status(2)], {(1, 1): _sample(0), (2, 1): _sample(0)})
    full = store.frame(None)
    assert full["type"] == "full" and full["keys"] == ["1/1", "2/1"]
    assert [len(v["track"]["seq"]) for v in full["vehicles"]] == [1, 1]
    store.publish([_status(1), _status(2)], {(1, 1): _sample(1), (2, 1): _sample(0)})  # 2 sent nothing new
    delta = store.frame(full["version"])
    tracks = {v["key"]: v["track"]["north"] for v in delta["vehicles"]}
    assert tracks == {"1/1": [1.0], "2/1": []}
    store.publish([_status(2)], {(2, 1): _sample(2)})  # vehicle 1 evicted by the link
    later = store.frame(delta["version"])
    assert later["keys"] == ["2/1"] and (1, 1) not in store.vehicles
    assert store.frame(later["version"])["vehicles"] == []  # nothing changed since


def test_not_judged_windows_are_kept_with_their_reasons_merged():
    store = LiveStore(CLASSES)
    store.publish([_status(1)], {})
    for k in range(3):
        store.add_classification((1, 1), _status(1, label="invalid", reason="not armed", t_window_end=10.0 + k))
    store.add_classification((1, 1), _status(1, label="unfamiliar", reason="residual 3x", t_window_end=20.0))
    spans = store.details((1, 1))["spans"]
    assert [(s["label"], s["reason"], s["count"]) for s in spans] == [("invalid", "not armed", 3),
                                                                        ("unfamiliar", "residual 3x", 1)]
    assert spans[0]["t0"] == 10.0 and spans[0]["t1"] == 12.0


def test_keys_and_bind_addresses_are_parsed_strictly():
    assert parse_key("3/1") == (3, 1)
    for bad in ("3", "3/1/2", "../1", "-1/1", "1/x", "9" * 9 + "/1"):
        assert parse_key(bad) is None
    assert parse_bind("8080") == ("127.0.0.1", 8080)
    assert parse_bind("0.0.0.0:80") == ("0.0.0.0", 80)
    assert parse_bind("[::1]:9000") == ("::1", 9000)
    for bad in ("", "host:", "host:99999", "x:y"):
        with pytest.raises(ValueError):
            parse_bind(bad)
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2")


def test_data_in_a_script_element_cannot_close_it_and_templates_escape():
    text = str(json_for_script({"name": "</script><script>alert(1)</script>", "amp": "a&b", "ls": "\u2028"}))
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    assert json.loads(text)["name"] == "</script><script>alert(1)</script>"
    html = render("live.html.j2", meta=json_for_script({}), title=MARKUP, tiles=False)
    assert MARKUP not in html and "&lt;script&gt;window.__pwned=1&lt;/script&gt;" in html


# --- the server -------------------------------------------------------------------------------------


@pytest.fixture
def server():
    store = LiveStore(CLASSES, {"title": "test"})
    store.publish([_status(1), _status(2, label=MARKUP)], {(1, 1): _sample(0), (2, 1): _sample(0)})
    srv = WebServer(store, "127.0.0.1", 0).start()
    yield srv
    srv.stop()


def _get(url: str, method: str = "GET") -> tuple[int, dict, bytes]:
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, method=method)
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, dict(exc.headers), exc.read()


def test_the_server_serves_the_page_its_data_and_plotly_from_the_package_read_only(server):
    status, headers, body = _get(server.url)
    assert status == 200 and b"/vendor/plotly.min.js" in body and b"https://" not in body
    policy = headers["Content-Security-Policy"]
    assert "script-src 'self'" in policy and "unsafe-eval" not in policy and "frame-ancestors 'none'" in policy
    status, headers, body = _get(server.url + "vendor/plotly.min.js")
    import plotly

    assert status == 200 and len(body) == (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").stat().st_size
    status, _, body = _get(server.url + "api/frame")
    frame = json.loads(body)
    assert status == 200 and frame["keys"] == ["1/1", "2/1"]
    assert _get(server.url + "api/vehicle/1/1")[0] == 200
    assert _get(server.url + "api/vehicle/9/9")[0] == 404
    assert _get(server.url + "api/vehicle/..%2F..%2Fetc/1")[0] == 404
    for method in ("POST", "PUT", "DELETE"):
        assert _get(server.url, method)[0] == 405, method
    assert _get(server.url + "static/../server.py")[0] == 404
    assert _get(server.url + "static/live.js")[0] == 200


def test_pages_get_a_full_frame_then_deltas_and_a_closed_page_is_dropped(server):
    import aiohttp

    async def run() -> tuple[dict, dict, int]:
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(server.url.replace("http", "ws") + "ws") as ws:
                await ws.send_str("anything: the page is read-only")  # ignored
                first = json.loads((await ws.receive(timeout=5)).data)
                server.store.publish([_status(1), _status(2)], {(1, 1): _sample(5), (2, 1): _sample(0)})
                second = json.loads((await ws.receive(timeout=5)).data)
                open_pages = len(server.pages)
        return first, second, open_pages

    first, second, open_pages = asyncio.run(run())
    assert first["type"] == "full" and len(first["vehicles"]) == 2 and open_pages == 1
    assert second["type"] == "delta" and second["version"] > first["version"]
    assert {v["key"]: v["track"]["north"] for v in second["vehicles"]}["1/1"] == [5.0]
    deadline = time.monotonic() + 5
    while server.pages and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not server.pages


def test_a_busy_port_is_an_error_and_a_public_address_warns():
    from mavclass.web.server import WebError
    from mavclass.web.view import LiveView

    said: list[str] = []
    view = LiveView("0.0.0.0:0", CLASSES, say=said.append)
    try:
        assert any("warning" in s and "other machines" in s for s in said), said
        with pytest.raises(WebError):
            WebServer(LiveStore(CLASSES), "0.0.0.0", view.server.port).start()
    finally:
        view.close()
    quiet: list[str] = []
    LiveView("127.0.0.1:0", CLASSES, say=quiet.append).close()
    assert not any("warning" in s for s in quiet)


# --- the live link keeps what a vehicle says, bounded ------------------------------------------------


def test_the_live_link_keeps_the_newest_statustext_lines_as_plain_text():
    from pymavlink.dialects.v20 import common as mavlink2

    from mavclass.live.session import free_udp_port
    from mavclass.telemetry.live import LiveLink
    from mavclass.telemetry.track import TEXTS_KEPT

    port = free_udp_port()
    mav = mavlink2.MAVLink(None, srcSystem=9, srcComponent=1)
    with LiveLink(f"udpin:127.0.0.1:{port}") as link, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav), ("127.0.0.1", port))
        for i in range(20):
            text = (MARKUP + str(i)).encode()[:45] + b"\x07\xff"
            s.sendto(mav.statustext_encode(2, text).pack(mav), ("127.0.0.1", port))
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            track = link.snapshot(last_seconds=0.0).get((9, 1))
            if track is not None and len(track.texts) == TEXTS_KEPT and "19" in track.texts[-1][2]:
                break
            time.sleep(0.05)
        texts = link.snapshot(last_seconds=0.0)[(9, 1)].texts
    assert len(texts) == TEXTS_KEPT
    assert texts[-1][1] == 2 and texts[-1][2].startswith("<script>") and "19" in texts[-1][2]
    assert all(c.isprintable() for _, _, t in texts for c in t)


# --- the report ------------------------------------------------------------------------------------


def test_the_report_is_one_file_with_no_external_reference_and_pinned_scripts(tmp_path):
    import base64
    import hashlib
    import html as html_lib
    import shutil

    from mavclass.labelling.fleet import label_logs
    from mavclass.web.report import render_report

    log = tmp_path / f"{MARKUP.replace('/', '_')}.tlog"
    shutil.copy(REPO / "logs" / "three-vehicles-spoof.tlog", log)
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\xfe\x00not a log" * 50)
    report = label_logs([log, junk, tmp_path / "missing.bin"], keep_path=True)
    html = render_report(report)
    assert html.count('class="vehicle') == 5  # three vehicles and two error rows, each with its reason
    assert MARKUP.replace("/", "_") not in html  # escaped wherever it is shown
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=\"(?!data:)", html)
    policy = html_lib.unescape(re.search(r'http-equiv="Content-Security-Policy" content="([^"]+)"', html).group(1))
    assert "connect-src 'none'" in policy and "unsafe-inline" not in policy.split("script-src")[1].split(";")[0]
    scripts = re.findall(r"<script>(.*?)</script>", html, re.S)
    assert len(scripts) == 3
    for body in scripts:
        digest = base64.b64encode(hashlib.sha256(body.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in policy
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', html, re.S).group(1))
    assert [len(log["vehicles"]) for log in data["logs"]] == [3, 1, 1]
    assert all(log["vehicles"][0]["why"] for log in data["logs"][1:])
    vehicles = data["logs"][0]["vehicles"]
    labels = [v["row"]["label"] for v in vehicles]  # the rotorcraft: unresolved, or named right (issue 20)
    assert labels[0] in ("rotorcraft", "quadcopter") and labels[1] == "fixed-wing"
    assert labels[2] in ("rotorcraft", "helicopter")
    assert vehicles[1]["row"]["mismatch"] and vehicles[1]["track"]["east"] and vehicles[1]["timeline"]["windows"] == 10
    assert math.isfinite(sum(x for x in vehicles[1]["track"]["east"] if x is not None))


def test_label_report_writes_the_page_with_the_scores_and_the_confusion_table(tmp_path):
    from mavclass.cli.main import cli

    truth = tmp_path / "truth.csv"
    truth.write_text("file,class,flight\nfixed-wing.tlog,fixed-wing,yes\nquadcopter.tlog,quadcopter,yes\n")
    out = tmp_path / "sub" / "report.html"
    res = CliRunner().invoke(cli, ["label", str(REPO / "logs" / "fixed-wing.tlog"), str(REPO / "logs" / "quadcopter.tlog"),
                                   "--truth", str(truth), "--report", str(out)])
    assert res.exit_code == 0, res.output
    html = out.read_text()
    assert 'id="confusion"' in html and "wrote " in res.output
    data = json.loads(re.search(r'id="data">(.*?)</script>', html, re.S).group(1))
    assert data["confusion"]["rows"] == ["fixed-wing", "quadcopter"]
    assert data["score"]["logs_scored"] == 2


def test_web_options_are_checked_before_anything_starts():
    from mavclass.cli.main import cli

    for args, hint in ((["listen", "--tiles", "http://127.0.0.1/{z}/{x}/{y}.png"], "needs --web"),
                       (["listen", "--web", "host:notaport"], "[HOST:]PORT"),
                       (["listen", "--web", "8080", "--tiles", "file:///etc/passwd"], "{z}"),
                       (["demo", "--web", "99999"], "0-65535")):
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 2 and hint in res.output, (args, res.output)


# --- the publisher ---------------------------------------------------------------------------------


def test_the_tangent_plane_is_within_a_metre_of_wgs84_over_two_kilometres():
    import pymap3d

    from mavclass.web.publish import latlon_offset, ned_to_latlon

    origin = (60.1, 24.9, 30.0)
    for north, east in ((2000.0, 0.0), (0.0, 2000.0), (-1500.0, 1400.0)):
        lat, lon = ned_to_latlon(north, east, origin)
        n, e, _ = pymap3d.geodetic2ned(lat, lon, origin[2], *origin)
        assert math.hypot(n - north, e - east) < 1.0
        dn, de = latlon_offset((lat, lon, 0.0), origin)
        assert math.hypot(dn - north, de - east) < 1.0


class _FakeLink:
    def __init__(self, tracks):
        self.tracks = tracks

    def snapshot(self, last_seconds=None):
        return {k: t.copy(last_seconds) for k, t in self.tracks.items()}


class _FakeMonitor:
    def __init__(self, tracks, statuses):
        self.link, self._rows = _FakeLink(tracks), statuses

    def rows(self):
        return self._rows

    def bad_packets(self):
        return {"bad_crc": 2}


def test_the_publisher_puts_local_and_global_vehicles_on_one_page_and_never_raises():
    from mavclass.live.status import VehicleStatus
    from mavclass.telemetry.track import Track
    from mavclass.web.publish import LivePublisher

    t = np.arange(0, 2000, 40.0)
    pos = np.column_stack([np.linspace(0, 20, t.size), np.zeros(t.size), -np.full(t.size, 50.0),
                           np.full(t.size, 10.0), np.zeros(t.size), np.zeros(t.size)])
    att = np.column_stack([np.zeros((t.size, 2)), np.full(t.size, 0.5), np.zeros((t.size, 3))])
    local = Track.from_arrays(t, pos, t, att, key=(1, 1))
    glob = Track.from_arrays(t, pos, t, att, key=(2, 1))
    glob.position_source, glob.origin = "GLOBAL_POSITION_INT", (47.0, 8.0, 400.0)
    statuses = [VehicleStatus(time=1.0, system_id=k, component_id=1, label="fixed-wing", classified=True)
                for k in (1, 2)]
    store = LiveStore(CLASSES)
    pub = LivePublisher(store)
    monitor = _FakeMonitor({(1, 1): local, (2, 1): glob}, statuses)
    for st in statuses:
        pub.on_status(st)
    pub.publish(monitor)
    frame = store.frame(None)
    tracks = {v["key"]: v["track"] for v in frame["vehicles"]}
    assert tracks["1/1"]["north"] == [20.0] and tracks["1/1"]["lat"] == [None]
    assert tracks["2/1"]["lat"][0] == pytest.approx(47.0 + 20 / 111_200, abs=2e-6)
    assert frame["bad_packets"] == {"bad_crc": 2} and pub.errors == 0
    assert store.details((1, 1))["track"]["speed"] == [10.0]
    broken = _FakeMonitor({}, statuses)
    broken.link = None  # a link that fails: counted, not raised into the listener's loop
    pub.publish(broken)
    assert pub.errors == 1 and "AttributeError" in pub.last_error


def test_a_tile_server_is_allowed_by_the_policy_and_offered_on_the_page():
    store = LiveStore(CLASSES, {"title": "tiles"})
    srv = WebServer(store, "127.0.0.1", 0, tiles="http://127.0.0.1:8811/{z}/{x}/{y}.png").start()
    try:
        status, headers, body = _get(srv.url)
    finally:
        srv.stop()
    policy = headers["Content-Security-Policy"]
    assert status == 200 and b'id="view-toggle"' in body
    assert "img-src 'self' data: blob: http://127.0.0.1:8811" in policy and "http://127.0.0.1:8811" in policy.split("connect-src")[1]
    meta = json.loads(re.search(rb'id="meta">(.*?)</script>', body, re.S).group(1))
    assert meta["tiles"] == "http://127.0.0.1:8811/{z}/{x}/{y}.png"


def test_pages_beyond_the_cap_are_refused_and_the_others_keep_their_frames():
    import aiohttp

    store = LiveStore(CLASSES)
    store.publish([_status(1)], {(1, 1): _sample(0)})
    srv = WebServer(store, "127.0.0.1", 0, max_pages=1).start()

    async def run() -> tuple[str, int]:
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(srv.url.replace("http", "ws") + "ws") as first:
                kind = json.loads((await first.receive(timeout=5)).data)["type"]
                try:
                    async with session.ws_connect(srv.url.replace("http", "ws") + "ws"):
                        return kind, 101
                except aiohttp.WSServerHandshakeError as exc:
                    return kind, exc.status

    try:
        kind, status = asyncio.run(run())
    finally:
        srv.stop()
    assert kind == "full" and status == 503
