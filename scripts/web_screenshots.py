"""The README's two pictures: the live page of ``mavclass demo --web`` and the report of
``mavclass label logs/ --report`` (docs/img/web-live.png, docs/img/report.png), in Debian's headless
chromium through Playwright (as tests/test_web_browser.py drives it; nothing is downloaded).

    python scripts/web_screenshots.py [--out docs/img]
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
TRUTH = "file,class,flight\n" + "".join(f"{k}.{ext},{k},yes\n" for k in ("quadcopter", "fixed-wing", "helicopter")
                                        for ext in ("tlog", "bin"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    from playwright.sync_api import sync_playwright

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="mavclass-shots-"))
    (work / "truth.csv").write_text(TRUTH)
    report = work / "report.html"
    subprocess.run([sys.executable, "-c", "from mavclass.cli.main import cli; cli()", "label", str(ROOT / "logs"),
                    "--truth", str(work / "truth.csv"), "--report", str(report)], check=True, capture_output=True)
    port = _free_port()
    demo = subprocess.Popen([sys.executable, "-c", "from mavclass.cli.main import cli; cli()", "demo", "--duration", "60",
                             "--json", "--web", f"127.0.0.1:{port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(str(work / "profile"), executable_path=args.chromium, args=ARGS,
                                                        headless=True, viewport={"width": 1400, "height": 1000})
            page = ctx.new_page()
            page.set_viewport_size({"width": 1400, "height": 1500})  # the fleet and the first log's plots
            page.goto(report.as_uri())
            page.wait_for_function("() => document.body.dataset.ready === '1'")
            page.evaluate("document.querySelector('.vehicle').scrollIntoView()")
            time.sleep(1.5)
            page.evaluate("window.scrollTo(0, 0)")
            page.screenshot(path=str(args.out / "report.png"))
            page.set_viewport_size({"width": 1400, "height": 1000})
            time.sleep(25)  # 25 s of flight: windows full, the spoofer flagged
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#vehicles tbody tr.mismatch", timeout=30_000)
            page.click("#vehicles tbody tr.mismatch")
            time.sleep(3)
            page.screenshot(path=str(args.out / "web-live.png"))
            ctx.close()
    finally:
        demo.terminate()
        demo.wait(10)
    print(f"wrote {args.out / 'web-live.png'} and {args.out / 'report.png'}")


if __name__ == "__main__":
    main()
