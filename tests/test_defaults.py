"""Default recipes: one per task, and each one's model fields are a valid cpu-profile config."""

from __future__ import annotations

import dataclasses

import pytest

from tcwm_gym.defaults import RECIPES, DefaultRecipe
from tcwm_gym.tasks import task_names
from tcwm_gym.world_model.config import get_profile


def test_every_task_has_a_recipe():
    assert sorted(RECIPES) == sorted(task_names())


@pytest.mark.parametrize("task", sorted(RECIPES))
def test_recipe_model_fields_build_the_model_config_training_uses(task):
    recipe = RECIPES[task]
    cfg = get_profile("cpu", **recipe.model_overrides())
    assert (cfg.frameskip, cfg.proprio_emb_dim) == (recipe.frameskip, recipe.proprio_emb_dim)


def test_overrides_follow_replaced_fields():
    recipe = dataclasses.replace(DefaultRecipe(episodes=10), proprio_emb_dim=32, frameskip=3)
    assert recipe.model_overrides() == {"frameskip": 3, "proprio_emb_dim": 32}
    with pytest.raises(ValueError):
        get_profile("cpu", **dataclasses.replace(recipe, proprio_emb_dim=0).model_overrides())


def test_a_dataset_of_another_policy_is_not_reused(tmp_path):
    from conftest import write_dot_dataset

    from tcwm_gym.defaults import check_policy, recipe_policy

    path = write_dot_dataset(tmp_path / "dots.h5", episodes=2, length=8, size=16)  # a "random" wall dataset
    check_policy(path, "random")
    with pytest.raises(ValueError, match="collected with policy 'random', the recipe asks for 'drift'"):
        check_policy(path, "drift")
    check_policy(path, "random", 1)  # collected at the default single step
    with pytest.raises(ValueError, match="collected at 1 MuJoCo steps per env step, the recipe asks for 5"):
        check_policy(path, "random", 5)
    assert recipe_policy("wall", RECIPES["wall"]) == (RECIPES["wall"].policy or "random")
    assert recipe_policy("pusht", DefaultRecipe(episodes=1)) == "mixed"


def test_rebuild_command_names_the_recipe_overrides():
    from tcwm_gym.defaults import rebuild_command

    assert rebuild_command("wall", 0, {}) == "tcwm build-default wall --seed 0"
    assert rebuild_command("reacher", 1, {"policy": "random", "episodes": 40}) == \
        "tcwm build-default reacher --seed 1 --episodes 40 --policy random"
    assert rebuild_command("pointmaze", 0, {"substeps": 5}) == "tcwm build-default pointmaze --seed 0 --substeps 5"
