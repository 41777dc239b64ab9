"""The README tells a new user what they need (issue 22 item 18): how to get the source before the
install command, every verdict of docs/verdicts.md, and the exit codes."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_quick_start_gets_the_source_before_installing_it():
    start = README.index("## Quick start")
    clone = README.find("git clone", start)
    install = README.find("pip install -e .", start)
    assert 0 < clone < install, "the quick start installs a folder it never said how to get"


def test_every_verdict_of_the_verdicts_doc_is_in_the_readme():
    doc = (ROOT / "docs" / "verdicts.md").read_text()
    table = doc[doc.index("| verdict |"):doc.index("\n\n", doc.index("| verdict |"))]
    verdicts = set(re.findall(r"^\| `([a-z-]+)`", table, re.M))
    assert {"rotorcraft", "ambiguous", "unfamiliar", "vtol"} <= verdicts
    missing = [v for v in sorted(verdicts) if f"`{v}`" not in README]
    assert missing == [], f"verdicts the README never names: {missing}"


def test_the_readme_documents_the_exit_codes():
    assert re.search(r"Exit status: 0 .*; 1 .*; 2 ", README, re.S)
