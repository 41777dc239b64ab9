"""Recipe files: the shipped ones are the recipes the shipped models were trained with; bad keys are errors."""

from pathlib import Path

import pytest

from mavclass.model.modelfile import load_model
from mavclass.training.plan import load_plan

ROOT = Path(__file__).resolve().parents[1]
RECIPE_KEYS_OF_V3 = ("lr", "batch_samples", "chunk_len", "epochs", "schedule", "targets", "smoothing_seconds",
                     "feature_key", "skip", "max_points", "validate_every", "warmup", "smooth_weight")


@pytest.mark.parametrize("name", ["default", "paper"])
def test_shipped_recipe_files_match_the_shipped_models_training_records(name):
    plan = load_plan(ROOT / "models" / "recipes" / f"{name}.toml")
    rec = load_model(ROOT / "mavclass" / "models" / f"{name}.pt").training
    recorded = rec["recipe"]
    ours = plan.recipe.as_dict()
    for key in RECIPE_KEYS_OF_V3:
        if key in recorded:
            assert ours[key] == recorded[key], key
    assert list(ours["split"]) == recorded["split"]
    data = rec["data"]
    assert list(plan.data.resolved_families()) == data["families"] and plan.data.per_class == data["per_class"]
    assert plan.data.resolved_derivatives() == data["derivatives"] and plan.seed == rec["seed"]
    assert plan.budget == rec["budget_seconds"]
    assert (list(plan.data.noise_augment) if plan.data.noise_augment else None) == data["noise_augment"]
    assert f" {plan.threads} threads" in rec["machine"]


@pytest.mark.parametrize("text, problem", [
    ("seed = 0\nbudjet = 5\n", "budjet"),
    ("[data]\nloss = [0, 1.5]\n", "data.loss"),
    ("[data]\nfamilies = ['blimps']\n", "blimps"),
    ("[training]\nbase = 'fast'\n", "training.base"),
    ("[training]\nlr = 'high'\n", "training.lr"),
    ("[training]\nrank_weight = 1.0\n", "rank_weight"),  # a removed experiment is an unknown key
    ("seed = [\n", "not valid TOML"),
    ("budget = nan\n", "finite"),
    ("a = " + "[" * 5000 + "\n", "not valid TOML"),  # nesting without end is refused, not a crash
    ("#" * 1_000_001, "larger than 1 MB"),
])
def test_bad_recipes_name_the_key(tmp_path, text, problem):
    path = tmp_path / "r.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=problem):
        load_plan(path)


def test_json_recipes_read_like_toml(tmp_path):
    path = tmp_path / "r.json"
    path.write_text('{"seed": 4, "data": {"families": ["missions"], "grid_rate": 10}, "training": {"epochs": 2}}')
    plan = load_plan(path)
    assert plan.seed == 4 and plan.data.grid_rate == 10.0 and plan.recipe.epochs == 2
    assert plan.data.resolved_derivatives() == "estimated"
