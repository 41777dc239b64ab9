"""Issue 21 in a real browser: the live page during a simulated fleet with a spoofer and a vehicle
that sends markup, and the label report opened offline with every request blocked."""

from __future__ import annotations

import io
import re
import socket
import threading
import time
from pathlib import Path

from tests.web_browser import browser_context, need_browser, save_screenshot

REPO = Path(__file__).resolve().parents[1]
MARKUP = "<script>window.__pwned=1</script><img src=x onerror=window.__pwned=2>"
STATUSTEXT = "<img src=x onerror=window.__pwned=2><b>hi</b>"  # 50 characters at most


def _hostile_vehicle(port: int, stop: threading.Event) -> None:
    """System 42: a quadrotor heartbeat, slow telemetry and a STATUSTEXT of markup every 0.5 s."""
    from pymavlink.dialects.v20 import common as mavlink2

    mav = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    n = 0
    try:
        while not stop.is_set():
            ms = int((time.monotonic() - t0) * 1000) + 1000
            packets = [mav.local_position_ned_encode(ms, 0.1 * n, 5.0, -10.0, 1.0, 0.0, 0.0),
                       mav.attitude_encode(ms, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0)]
            if n % 5 == 0:
                packets += [mav.heartbeat_encode(2, 3, 128, 0, 4), mav.statustext_encode(4, STATUSTEXT.encode())]
            for p in packets:
                sock.sendto(p.pack(mav), ("127.0.0.1", port))
            n += 1
            stop.wait(0.1)
    finally:
        sock.close()


def test_live_page_shows_every_vehicle_highlights_the_spoofer_and_keeps_updating(tmp_path):
    need_browser()
    from mavclass.cli.listen_cmd import load_classifier
    from mavclass.live.session import ListenConfig, free_udp_port, run_listen
    from mavclass.web.view import LiveView
    from sim.mavlink.demo_fleet import demo_spec, fly_demo
    from sim.mavlink.streamer import open_output

    classifier = load_classifier(None)
    port = free_udp_port()
    view = LiveView("127.0.0.1:0", classifier.class_names, title="mavclass test <b>fleet</b>",
                    window=classifier.window_seconds)
    spec, spoof = demo_spec("quadcopter:1,fixed-wing:1,helicopter:1", "fixed-wing")
    stop, ready, errors = threading.Event(), threading.Event(), []
    sim = threading.Thread(target=fly_demo, args=(spec, spoof, 45.0, 3.0, 1, open_output(f"udpout:127.0.0.1:{port}"),
                                                  stop, errors, lambda line: None), kwargs={"ready": ready}, daemon=True)
    hostile = threading.Thread(target=_hostile_vehicle, args=(port, stop), daemon=True)
    cfg = ListenConfig(connection=f"udpin:127.0.0.1:{port}", table=False, request_streams=False, say=lambda s: None)
    listener = threading.Thread(target=run_listen, args=(cfg, classifier), daemon=True,
                                kwargs={"stop": stop, "stdout": io.StringIO(), "view": view})
    listener.start()
    sim.start()
    hostile.start()
    ready.set()
    try:
        deadline = time.monotonic() + 60  # the simulator's set-up: a loaded machine takes longer to start sending
        while not any(k in view.store.vehicles for k in ((1, 1), (2, 1), (3, 1), (4, 1))) and time.monotonic() < deadline:
            time.sleep(0.1)
        with browser_context() as ctx:
            page = ctx.new_page()
            page_errors: list[str] = []
            page.on("pageerror", lambda e: page_errors.append(str(e)))
            t_open = time.monotonic()
            page.goto(view.url)
            # every vehicle (four simulated, the hostile one) within 10 s of opening the page
            page.wait_for_function("() => document.querySelectorAll('#vehicles tbody tr').length >= 5", timeout=10_000)
            assert time.monotonic() - t_open < 10.0
            keys = page.eval_on_selector_all("#vehicles tbody tr", "rows => rows.map(r => r.dataset.key)")
            assert sorted(keys) == ["1/1", "2/1", "3/1", "4/1", "42/1"], keys
            # the spoofer (system 3: a fixed-wing declaring a helicopter) is flagged, highlighted, on top, alerted
            page.wait_for_selector("#vehicles tbody tr.mismatch", timeout=40_000)  # one full window of flight
            top = page.eval_on_selector("#vehicles tbody tr", "r => [r.dataset.key, r.className]")
            assert top[0] == "3/1" and "mismatch" in top[1], top
            assert page.eval_on_selector_all("#vehicles tbody tr.mismatch", "rs => rs.map(r => r.dataset.key)") == ["3/1"]
            assert "3/1" in page.inner_text("#alerts")
            # the since-seen roll trim has its column, explained on hover
            assert page.get_attribute("th[data-col='trim']", "title").startswith("since seen: the body roll trim")
            # sorting by a column keeps MISMATCH first
            page.click("th[data-col='sys']")
            page.click("th[data-col='sys']")
            assert page.eval_on_selector("#vehicles tbody tr", "r => r.dataset.key") == "3/1"
            # the page keeps updating: new frames and a fresh age
            frames = int(page.evaluate("document.body.dataset.frames"))
            page.wait_for_function(f"() => Number(document.body.dataset.frames) >= {frames + 2}", timeout=3_000)
            # the markup a vehicle sent is shown as text and never runs
            page.wait_for_function("() => document.querySelector(\"tr[data-key='42/1'] td[data-col='text']\")"
                                   ".textContent.includes('<img src=x onerror')", timeout=5_000)
            assert page.evaluate("window.__pwned") is None
            assert page.query_selector("#vehicles img") is None and page.query_selector("#vehicles script") is None
            assert page.title().startswith("(!) mavclass test <b>fleet</b>")  # the title is text, not markup
            page.click("tr[data-key='3/1']")
            page.wait_for_function("() => document.getElementById('detail-title').textContent.includes('3/1')", timeout=3_000)
            page.wait_for_selector("#timeline .main-svg", timeout=3_000)
            time.sleep(0.5)
            save_screenshot(page, tmp_path, "web-live.png")
            assert not page_errors, page_errors
    finally:
        stop.set()
        listener.join(10)
        sim.join(5)
        hostile.join(2)
        view.close()
    assert not errors, errors
    assert not view.server.pages, "pages dropped when the browser closed"
    assert view.publisher.errors == 0 and view.server.errors == 0, (view.publisher.last_error, view.server.last_error)


def test_report_opens_offline_and_shows_every_vehicle_and_verdict(tmp_path):
    need_browser()
    import shutil

    from mavclass.labelling.fleet import label_logs
    from mavclass.labelling.scoring import score_report
    from mavclass.web.report import write_report

    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(REPO / "logs" / "three-vehicles-spoof.tlog", logs / "three-vehicles-spoof.tlog")
    shutil.copy(REPO / "logs" / "fixed-wing.tlog", logs / f"{MARKUP[:40].replace('/', '_')}.tlog")
    report = label_logs([logs], keep_path=True)
    truth = {"three-vehicles-spoof.tlog": {"file": "three-vehicles-spoof.tlog", "class": "quadcopter"}}
    score = score_report(report.rows, truth, report.class_names)
    out = write_report(report, tmp_path / "report.html", score)
    url = out.resolve().as_uri()
    attempted: list[str] = []
    with browser_context(offline=True) as ctx:
        def route(r):
            if r.request.url == url:
                return r.continue_()
            attempted.append(r.request.url)
            return r.abort()

        ctx.route("**/*", route)
        page = ctx.new_page()
        page_errors: list[str] = []
        page.on("pageerror", lambda e: page_errors.append(str(e)))
        page.goto(url)
        page.wait_for_function("() => document.body.dataset.ready === '1'", timeout=10_000)
        rows = page.eval_on_selector_all("#rows tbody tr", "rs => rs.map(r => [r.dataset.log, r.dataset.sys, "
                                         "r.dataset.verdict, r.className])")
        by = {(log, sys): (verdict, cls) for log, sys, verdict, cls in rows}
        assert len(rows) == 4, rows
        assert by[("three-vehicles-spoof.tlog", "2")] == ("fixed-wing", "mismatch")
        for sys, named in (("1", "quadcopter"), ("3", "helicopter")):  # unresolved, or named right (issue 20)
            assert by[("three-vehicles-spoof.tlog", sys)][0] in ("rotorcraft", named)
        hostile_name = next(log for log, _ in by if log != "three-vehicles-spoof.tlog")
        assert hostile_name.startswith("<script>") and by[(hostile_name, "1")][0] == "fixed-wing"
        assert page.evaluate("window.__pwned") is None
        assert "<script>window.__pwned" in page.inner_text("#rows")
        assert page.inner_text("#mismatch-count") == "1"
        assert page.query_selector("#confusion") is not None
        page.evaluate("document.querySelector('.vehicle').scrollIntoView()")
        page.wait_for_selector(".vehicle[data-drawn] .timeline-plot .main-svg", timeout=5_000)
        page.evaluate("window.scrollTo(0, 0)")
        save_screenshot(page, tmp_path, "report.png")
        assert not page_errors, page_errors
    assert attempted == [], f"the report asked the network for {attempted}"


def test_tiles_come_from_the_given_server_only_and_carry_the_global_tracks(tmp_path):
    need_browser()
    import http.server
    import io as _io

    from PIL import Image

    from mavclass.web.server import WebServer
    from mavclass.web.store import LiveStore

    buf = _io.BytesIO()
    Image.new("RGB", (256, 256), (190, 225, 190)).save(buf, "PNG")
    png, hits = buf.getvalue(), []

    class Tiles(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - the http.server name
            hits.append(self.path)
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.send_header("Access-Control-Allow-Origin", "*")
            self.end_headers()
            self.wfile.write(png)

        def log_message(self, *args):
            pass

    tiles = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Tiles)
    threading.Thread(target=tiles.serve_forever, daemon=True).start()
    store = LiveStore(["quadcopter", "fixed-wing", "helicopter"], {"title": "tiles"})
    for i in range(5):
        doc = {"system_id": 5, "component_id": 1, "label": "fixed-wing", "declared_name": "fixed-wing", "mismatch": False}
        store.publish([doc], {(5, 1): {"time_ms": 1000.0 + i, "t": time.time(), "north": 10.0 * i, "east": 0.0,
                                       "lat": 47.0 + 1e-4 * i, "lon": 8.0, "yaw": 0.0}})
    url = f"http://127.0.0.1:{tiles.server_address[1]}/{{z}}/{{x}}/{{y}}.png"
    srv = WebServer(store, "127.0.0.1", 0, tiles=url).start()
    other: list[str] = []
    try:
        with browser_context() as ctx:
            ctx.on("request", lambda r: other.append(r.url) if not r.url.startswith(("http://127.0.0.1", "data:", "blob:"))
                   else None)
            page = ctx.new_page()
            page.goto(srv.url)
            page.wait_for_selector("#tilemap .maplibregl-canvas", timeout=10_000)
            deadline = time.monotonic() + 10
            while not hits and time.monotonic() < deadline:
                time.sleep(0.1)
            save_screenshot(page, tmp_path, "web-tiles.png")
            assert "1 of 1 vehicle(s) report a global position" in page.inner_text("#frame-note")
            page.click("#view-toggle")  # and back to the metric grid
            page.wait_for_selector("#map .main-svg", timeout=5_000)
    finally:
        srv.stop()
        tiles.shutdown()
    assert hits and all(re.fullmatch(r"/\d+/\d+/\d+\.png", h) for h in hits), hits
    assert other == [], other
