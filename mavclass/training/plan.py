"""A training plan: what ``mavclass train`` does, as one recipe file (TOML or JSON) instead of 30 options.

A plan file has top-level run settings (``seed``, ``budget``, ``threads``,
``init``), a ``[data]`` table (what to train on: :class:`DataPlan`) and a
``[training]`` table (``base``, a recipe of :mod:`mavclass.training.recipes`,
plus any :class:`~mavclass.training.recipes.Recipe` field to change). Every key
is checked: a misspelt key is an error naming it, never silently ignored (a
top-level ``description`` is free text). Paths in a plan (``logs``,
``datasets``, ``manifest``, ``init``) are taken as given, relative to the
working folder like those on the command line. The shipped models' plans are
``models/recipes/*.toml``.

Rates have one name per meaning: ``sim_rate`` (the simulator's sample rate,
analytic path), ``telemetry_rates`` (the MAVLink message rates the telemetry
path draws from) and ``grid_rate`` (the window grid the classifier resamples to).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import tomllib

from mavclass.training.recipes import RECIPES, Recipe, get_recipe

FAMILIES = ("paper", "missions")
DERIVATIVES = ("analytic", "estimated")
TELEMETRY_WORLDS = ("default", "autopilot")  # as sim.mavlink.autopilot_world.TELEMETRY_WORLDS (plans load without sim)
MAX_RECIPE_BYTES = 1_000_000


@dataclass(frozen=True)
class DataPlan:
    """What to train on: simulated families, datasets and logs, and how they become windows."""

    families: tuple[str, ...] = ()  # empty and no datasets/logs: ("paper",)
    per_class: int = 1000  # flights per class and family
    seconds: float | None = None  # per simulated flight (default: the window, +2 s on the telemetry path)
    derivatives: str | None = None  # analytic | estimated (default: analytic for paper alone, else estimated)
    window: float = 10.0  # window seconds
    sim_rate: float = 100.0  # Hz, the simulator's sample rate on the analytic path
    grid_rate: float | None = None  # Hz, the window grid on the telemetry path (default 25, or the logs' model's)
    telemetry_rates: tuple[float, float] = (4.0, 50.0)  # Hz, MAVLink message rates drawn per group
    loss: tuple[float, float] = (0.0, 0.3)  # packet loss fractions drawn per group
    telemetry_world: str = "default"  # default | autopilot (sim.mavlink.autopilot_world: estimator, AHRS, own rates)
    wind: str | None = None  # gusty | calm for missions (None: the family's default)
    airframe_sizes: str | None = None  # "inner": leave out each class's smallest and largest sixth (held-out check)
    noise_augment: tuple[float, float] | None = None  # (sx, sd): also train on a noisy copy (the paper's noise)
    datasets: tuple[str, ...] = ()  # simulator .npz files (analytic path)
    logs: tuple[str, ...] = ()  # labelled logs or folders of them
    manifest: str | None = None  # CSV of file,label rows

    def resolved_families(self) -> tuple[str, ...]:
        """The families to simulate: paper when nothing else is given."""
        if not self.families and not self.datasets and not self.logs and not self.manifest:
            return ("paper",)
        return self.families

    def resolved_derivatives(self) -> str:
        """Logs always go through the telemetry path; simulated flights mixed with them must too."""
        if self.derivatives:
            return self.derivatives
        only_paper = set(self.resolved_families()) <= {"paper"}
        return "analytic" if only_paper and not (self.logs or self.manifest) else "estimated"


@dataclass(frozen=True)
class TrainingPlan:
    """One training run: data, recipe, seed, budget and threads."""

    data: DataPlan = field(default_factory=DataPlan)
    recipe: Recipe = field(default_factory=lambda: get_recipe("default").with_(targets="dynamic"))
    seed: int = 0
    budget: float | None = None  # seconds of training (None: the recipe's epochs)
    threads: int = 2
    init: str | None = None  # a model file to fine-tune

    def with_(self, **changes: Any) -> TrainingPlan:
        """A copy with run settings (``seed``, ``budget``, ...) or data fields (``data_families``, ...) changed."""
        data = {k[5:]: v for k, v in changes.items() if k.startswith("data_")}
        run = {k: v for k, v in changes.items() if not k.startswith("data_")}
        return replace(self, data=replace(self.data, **data), **run)


def _pair(value: Any, key: str, upper: float | None = None) -> tuple[float, float]:
    """A (lo, hi) pair from a number or a two-item list; lo <= hi, both >= 0 (and < ``upper``)."""
    items = value if isinstance(value, list | tuple) else [value]
    if len(items) == 1:
        items = list(items) * 2
    if len(items) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
        raise ValueError(f"{key}: expected a number or [lo, hi], got {value!r}")
    lo, hi = float(items[0]), float(items[1])
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo or (upper is not None and hi >= upper):
        bound = f" < {upper:g}" if upper is not None else ""
        raise ValueError(f"{key}: expected 0 <= lo <= hi{bound}, got {value!r}")
    return lo, hi


def _typed(key: str, value: Any, kind: type, positive: bool = False) -> Any:
    """``value`` as ``kind`` (int or float; an int is a fine float), or a ValueError naming ``key``."""
    ok = isinstance(value, int | float) if kind is float else isinstance(value, kind)
    if isinstance(value, bool) and kind is not bool or not ok:
        raise ValueError(f"{key}: expected {kind.__name__}, got {value!r}")
    value = kind(value)
    if kind is float and not math.isfinite(value):
        raise ValueError(f"{key}: must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{key}: must be > 0, got {value!r}")
    return value


def _strings(key: str, value: Any) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str) for v in items):
        raise ValueError(f"{key}: expected a list of strings, got {value!r}")
    return tuple(items)


def data_plan(table: dict) -> DataPlan:
    """A checked :class:`DataPlan` from a ``[data]`` table."""
    known = {f.name for f in fields(DataPlan)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"[data]: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"data.{key}"
        if key in ("families", "datasets", "logs"):
            out[key] = _strings(name, value)
        elif key in ("derivatives", "wind", "manifest", "airframe_sizes", "telemetry_world"):
            out[key] = _typed(name, value, str)
        elif key == "per_class":
            out[key] = _typed(name, value, int, positive=True)
        elif key in ("telemetry_rates", "loss", "noise_augment"):
            out[key] = _pair(value, name, 1.0 if key == "loss" else None)
        else:
            out[key] = _typed(name, value, float, positive=True)
    plan = DataPlan(**out)
    bad = [f for f in plan.families if f not in FAMILIES]
    if bad:
        raise ValueError(f"data.families: unknown {', '.join(bad)}; known: {', '.join(FAMILIES)}")
    if plan.derivatives is not None and plan.derivatives not in DERIVATIVES:
        raise ValueError(f"data.derivatives: expected one of {', '.join(DERIVATIVES)}, got {plan.derivatives!r}")
    if plan.airframe_sizes not in (None, "inner", "outer"):
        raise ValueError(f"data.airframe_sizes: expected inner or outer, got {plan.airframe_sizes!r}")
    if plan.telemetry_world not in TELEMETRY_WORLDS:
        raise ValueError(f"data.telemetry_world: expected one of {', '.join(TELEMETRY_WORLDS)}, "
                         f"got {plan.telemetry_world!r}")
    if plan.telemetry_rates[0] <= 0:
        raise ValueError("data.telemetry_rates: rates must be > 0")
    return plan


def training_recipe(table: dict) -> Recipe:
    """A :class:`Recipe` from a ``[training]`` table: ``base`` (default: default) plus changed fields."""
    table = dict(table)
    base = table.pop("base", "default")
    if base not in RECIPES:
        raise ValueError(f"training.base: unknown recipe {base!r}; known: {', '.join(RECIPES)}")
    recipe = get_recipe(base).with_(targets="dynamic")
    known = {f.name: getattr(recipe, f.name) for f in fields(Recipe)}
    unknown = sorted(set(table) - set(known) - {"name"})
    if unknown:
        raise ValueError(f"[training]: unknown key(s) {', '.join(unknown)}; known: base, {', '.join(sorted(known))}")
    changes: dict[str, Any] = {}
    for key, value in table.items():
        current = known[key]
        if isinstance(current, tuple):
            if not isinstance(value, list | tuple) or len(value) != len(current):
                raise ValueError(f"training.{key}: expected a list of {len(current)} numbers, got {value!r}")
            changes[key] = tuple(_typed(f"training.{key}", v, float) for v in value)
        else:
            changes[key] = _typed(f"training.{key}", value, type(current))
    return recipe.with_(**changes)


def plan_from_dict(doc: dict) -> TrainingPlan:
    """A checked :class:`TrainingPlan` from a parsed recipe file."""
    top = {"seed", "budget", "threads", "init", "data", "training", "description"}
    unknown = sorted(set(doc) - top)
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(top))}")
    for table in ("data", "training"):
        if not isinstance(doc.get(table, {}), dict):
            raise ValueError(f"{table}: expected a table")
    budget = doc.get("budget")
    return TrainingPlan(
        data=data_plan(doc.get("data", {})),
        recipe=training_recipe(doc.get("training", {})),
        seed=_typed("seed", doc.get("seed", 0), int),
        budget=None if budget is None else _typed("budget", budget, float, positive=True),
        threads=_typed("threads", doc.get("threads", 2), int, positive=True),
        init=None if doc.get("init") is None else _typed("init", doc["init"], str),
    )


def load_plan(source: str | Path) -> TrainingPlan:
    """The plan in a .toml or .json file, or the built-in recipe called ``source`` (default, paper) with the
    default data. Any problem raises ValueError naming the file and the key."""
    if str(source) in RECIPES and not Path(source).is_file():
        return TrainingPlan(recipe=get_recipe(str(source)).with_(targets="dynamic"))
    path = Path(source)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_RECIPE_BYTES + 1)  # bounded: /dev/zero is not a recipe
    except OSError as exc:
        raise ValueError(f"cannot read recipe {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_RECIPE_BYTES:
        raise ValueError(f"recipe {path}: larger than 1 MB, not a recipe")
    try:
        text = raw.decode("utf-8")
        doc = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ValueError(f"recipe {path}: not valid {'JSON' if path.suffix.lower() == '.json' else 'TOML'} "
                         f"({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"recipe {path}: expected a table at the top")
    try:
        return plan_from_dict(doc)
    except ValueError as exc:
        raise ValueError(f"recipe {path}: {exc}") from None
