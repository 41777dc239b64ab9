"""Code boundaries (issue 14): no import circles, the simulator imports nothing from the tool, and
the tool's listen and label paths import no simulator code."""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mavclass", "sim")


def _modules() -> dict[str, Path]:
    mods = {}
    for base in PACKAGES:
        for p in (ROOT / base).rglob("*.py"):
            parts = p.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = p
    return mods


def _targets(mod: str, path: Path, node: ast.AST, mods: dict[str, Path]) -> list[str]:
    """Modules an import statement names (every import, also those inside functions)."""
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            parts = pkg.split(".")
            base = ".".join(parts[: len(parts) - node.level + 1])
            target = base + ("." + node.module if node.module else "")
        else:
            target = node.module or ""
        names = [f"{target}.{a.name}" for a in node.names]
        return [n if n in mods else target for n in names]
    return [a.name for a in node.names]


@functools.cache
def import_graph() -> dict[str, set[str]]:
    """Module -> modules it imports (parsed once per session; the tests only read it)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for t in _targets(mod, path, node, mods):
                    while t and t not in mods:
                        t = t.rsplit(".", 1)[0] if "." in t else ""
                    if t and t != mod and not mod.startswith(t + "."):  # a package's own __init__ is not a circle
                        graph[mod].add(t)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_walker_finds_a_planted_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    assert circles(import_graph()) == []


def test_the_simulator_imports_nothing_from_the_tool():
    graph = import_graph()
    bad = sorted((m, t) for m, ts in graph.items() if m.startswith("sim") for t in ts if t.startswith("mavclass"))
    assert bad == []


def test_label_and_listen_load_no_simulator_code(tmp_path):
    code = f"""
import sys
from mavclass.labelling.fleet import label_logs
from mavclass.live.session import run_listen, ListenConfig
import mavclass.cli.label_cmd, mavclass.cli.listen_cmd, mavclass.live.table
report = label_logs([{str(ROOT / 'logs' / 'quadcopter.tlog')!r}])
assert len(report.rows) == 1, report.rows
loaded = sorted(m for m in sys.modules if m == "sim" or m.startswith("sim."))
print("SIM", loaded)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "SIM []" in proc.stdout, proc.stdout


# The subpackages of mavclass/ in the order of the data path (issue 23): a package may import
# only itself and the packages before it. `mavclass` alone (the root: __init__ and api) comes
# after every library package and before the command layer.
LAYERS = (
    "mavclass.outputs",  # atomic writers, JSON, short names: used by every layer
    "mavclass.telemetry",  # bytes -> Tracks -> windows
    "mavclass.verdicts",  # gate, calibration, evidence, verdicts (numpy over losses)
    "mavclass.model",  # the PIRNN and the classifier (losses per class)
    "mavclass.labelling",  # logs -> labelled vehicles, reports, scores
    "mavclass.live",  # live link -> monitor -> status, table, session
    "mavclass.web",  # the live web page and the HTML report (reads live, labelling, verdicts)
    "mavclass.training",  # simulated data, training, evaluation, calibration fitting
    "mavclass",  # the public API (mavclass/api.py)
    "mavclass.cli",  # click commands
    "mavclass.bench",  # benchmarks
)


def layer_of(module: str) -> int | None:
    """Index in LAYERS of the subpackage that holds ``module`` (None outside mavclass)."""
    best = None
    for i, pkg in enumerate(LAYERS):
        if module == pkg or module.startswith(pkg + "."):
            if best is None or len(pkg) > len(LAYERS[best]):
                best = i
    return best


def layering_violations(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Imports that go against the data path: a module importing a later layer."""
    bad = []
    for mod, targets in graph.items():
        here = layer_of(mod)
        if here is None:
            continue
        for t in targets:
            there = layer_of(t)
            if there is not None and there > here:
                bad.append((mod, t))
    return sorted(bad)


def test_the_layer_check_finds_an_import_against_the_data_path():
    assert layering_violations({"mavclass.telemetry.track": {"mavclass.live.monitor"}}) == [
        ("mavclass.telemetry.track", "mavclass.live.monitor")]
    assert layering_violations({"mavclass.live.monitor": {"mavclass.telemetry.track"}}) == []


def test_every_mavclass_module_lives_in_a_layer_and_imports_only_earlier_layers():
    graph = import_graph()
    roots = sorted(m for m in graph if m.startswith("mavclass.") and m.count(".") == 1
                   and not any(m == p for p in LAYERS) and m != "mavclass.api")
    assert roots == [], f"modules at the package root outside the layers: {roots}"
    assert layering_violations(graph) == []
