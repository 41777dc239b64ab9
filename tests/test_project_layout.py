"""The README's "Project layout" tree names every folder of the package and the repository's top
level, and no folder that does not exist (issue 23)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP = {".ci", ".git", ".github", "build", "dist", "__pycache__", ".pytest_cache", ".ruff_cache"}


def readme_folders(text: str) -> set[str]:
    """Folders listed in the README's Project layout block (lines starting ``name/``)."""
    section = text.split("## Project layout", 1)[1]
    block = section.split("```", 2)[1]
    return {m.group(1).rstrip("/") for m in re.finditer(r"^([\w./-]+/)\s", block, re.M)}


def repo_folders() -> set[str]:
    """Top-level folders, the packages' subfolders and models/' subfolders that hold files."""
    out = set()
    for top in ROOT.iterdir():
        if top.is_dir() and top.name not in SKIP and not top.name.startswith(".") and not top.name.endswith(".egg-info"):
            out.add(top.name)
    for pkg in ("mavclass", "sim", "models"):
        for sub in (ROOT / pkg).iterdir():
            if sub.is_dir() and sub.name not in SKIP and any(f.is_file() for f in sub.rglob("*") if "__pycache__" not in f.parts):
                out.add(f"{pkg}/{sub.name}")
    return out


def test_the_parser_reads_a_layout_block():
    text = "x\n## Project layout\n\n```\nmavclass/  the tool\nmavclass/live/   live\n```\n"
    assert readme_folders(text) == {"mavclass", "mavclass/live"}


def test_the_readme_layout_matches_the_folders():
    listed = readme_folders((ROOT / "README.md").read_text())
    actual = repo_folders()
    assert sorted(actual - listed) == [], "folders missing from the README's Project layout"
    assert sorted(listed - actual) == [], "README's Project layout names folders that do not exist"
