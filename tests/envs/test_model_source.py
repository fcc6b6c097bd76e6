"""resolve_world_model: the one resolver of checkpoint= / a path / a loaded model, and no env import cycle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from wall_checkpoint import build_wall_checkpoint

import tcwm_gym.envs as envs
from tcwm_gym.envs import model_source
from tcwm_gym.envs.model_source import clear_model_cache, resolve_world_model
from tcwm_gym.world_model.api import TCWMWorldModel

ENVS_DIR = Path(envs.__file__).parent


def _env_imports(module: str) -> set[str]:
    """``tcwm_gym.envs`` modules that ``module`` imports anywhere (top level or inside functions)."""
    tree = ast.parse((ENVS_DIR / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tcwm_gym.envs."):
            out.add(node.module.split(".")[2])
    return out


def test_the_env_modules_form_no_import_cycle():
    graph = {m.stem: _env_imports(m.stem) for m in ENVS_DIR.glob("*.py") if m.stem != "__init__"}

    def reaches(start: str, target: str, seen: set[str]) -> bool:
        return any(n == target or (n not in seen and reaches(n, target, seen | {n})) for n in graph.get(start, ()))

    cyclic = sorted(m for m in graph if reaches(m, m, {m}))
    assert not cyclic, f"import cycle through {cyclic}: {graph}"
    assert graph["model_source"] == set()  # the resolver depends on no env module
    assert "model_source" in graph["factory"] & graph["latent_wrapper"] & graph["planning_env"]


def test_resolver_module_is_torch_free_at_import():
    code = "import sys, tcwm_gym.envs.model_source; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return build_wall_checkpoint(tmp_path_factory.mktemp("resolve"))[0]


def test_path_loaded_model_and_cache(ckpt):
    clear_model_cache()
    wm = resolve_world_model(ckpt, "wall")
    assert isinstance(wm, TCWMWorldModel) and wm.encoder is not None
    assert resolve_world_model(str(ckpt), "Wall") is wm  # one model per file within the process
    assert resolve_world_model(wm, "wall") is wm and resolve_world_model(wm, None) is wm
    clear_model_cache()
    assert resolve_world_model(ckpt, "wall") is not wm


def test_wrong_task_and_missing_default_are_one_line_errors(ckpt, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="trained for task 'wall', not 'reacher'") as err:
        resolve_world_model(ckpt, "reacher")
    assert "\n" not in str(err.value)
    monkeypatch.setenv(model_source.CHECKPOINT_DIR_ENV, str(tmp_path))
    with pytest.raises(FileNotFoundError, match="tcwm build-default wall"):
        resolve_world_model(None, "wall")
    with pytest.raises(ValueError, match="pass checkpoint=PATH"):
        resolve_world_model(None, None)
