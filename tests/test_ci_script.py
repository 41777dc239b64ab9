"""CI does what the README tells a user to do (issue 22 item 1): a fresh virtual environment, the
README's install command in it, then its test command. CI that installs into the system interpreter
cannot see a test that breaks in a venv."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / ".ci" / "run"


def _readme_test_command() -> str:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"Run the tests:\s*```bash\n(.*?)\n```", text, re.S)
    assert block, "the README lost its 'Run the tests' block"
    return block.group(1).strip()


def _ci_lines() -> list[str]:
    return [line.strip() for line in CI.read_text().splitlines()]


def test_ci_runs_the_readmes_install_and_test_commands_verbatim():
    command = _readme_test_command()
    install, test = command.rsplit(" && ", 1)
    assert install.startswith("pip install torch==2.13.0 && "), "torch's CPU pin must come first"
    lines = _ci_lines()
    assert install in lines, f"CI does not run the README's install command: {install}"
    assert test in lines, f"CI does not run the README's test command: {test}"
    assert lines.index(install) < lines.index(test)


def test_ci_installs_into_a_fresh_venv_not_the_system_interpreter():
    lines = _ci_lines()
    install = _readme_test_command().rsplit(" && ", 1)[0]
    venv = next((i for i, line in enumerate(lines) if re.match(r"python3 -m venv \S+", line)), None)
    activate = next((i for i, line in enumerate(lines)
                     if re.match(r'(source|\.) "?\S*/bin/activate"?$', line)), None)
    assert venv is not None, "CI creates no virtual environment"
    assert activate is not None and venv < activate < lines.index(install)
    assert "--system-site-packages" not in CI.read_text()
    # nothing is installed with the system interpreter before the venv is active
    assert not any("pip install" in line for line in lines[:activate] if not line.startswith("#"))


def test_ci_lints_inside_the_venv_and_is_valid_bash():
    lines = _ci_lines()
    activate = next(i for i, line in enumerate(lines) if line.rstrip('"').endswith("/bin/activate"))
    ruff = [i for i, line in enumerate(lines) if "ruff check" in line and not line.startswith("#")]
    assert ruff and all(i > activate for i in ruff)
    assert subprocess.run(["bash", "-n", str(CI)], capture_output=True).returncode == 0
    assert "set -euo pipefail" in CI.read_text()
