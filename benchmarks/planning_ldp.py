"""The LDP side of the planning benchmark: its settings, the dataset it trains on, its planner.

An LDP row asks for a trained planner + IDM (:mod:`agents.ldp`) in the world model's latents; it
is trained once per (settings, model) into ``<run>/ldp-<settings hash>-<model id>/`` and reused by
every row that differs only in H_a, which is chosen at evaluation. ``--ldp-data TASK=PATH`` trains
on another dataset of the task (e.g. more demos merged with ``tcwm merge``) as its own planner and rows.
"""

from __future__ import annotations

import argparse
import json
import shutil
from functools import lru_cache
from pathlib import Path
from typing import Any

from benchmarks import common
from tcwm_gym.world_model.checkpoint import header_digest

__all__ = ["ldp_data", "data_tag", "ldp_settings", "train_ldp_for", "keep_loss_curve", "ldp_used"]


def ldp_data(args: argparse.Namespace, task: str | None) -> Path | None:
    """The dataset ``--ldp-data TASK=PATH`` names for ``task`` (``None``: the world model's own)."""
    named = common.named_paths(getattr(args, "ldp_data", None) or [], "--ldp-data", "TASK=PATH",
                               "lift=runs/ldp_data/lift200.h5")
    return named.get(task)


@lru_cache(maxsize=None)
def data_tag(path: Path) -> str:
    """``<file name>:<episodes>`` of a dataset, opened once per process (every row of a task asks)."""
    from tcwm_gym.data import OfflineDataset

    with OfflineDataset(path) as ds:
        return f"{path.name}:{len(ds)}"


def ldp_settings(args: argparse.Namespace, goal: bool, task: str | None = None) -> dict[str, Any]:
    """The LDP options of this run (``LDPConfig`` field names, plus ``data`` with ``--ldp-data``)."""
    from agents.ldp import LDPConfig

    out = {"horizon": args.ldp_horizon, "execute": args.ldp_execute, "diffusion_steps": args.ldp_diffusion_steps,
           "steps": args.ldp_steps, "goal_conditioned": goal}
    if args.ldp_condition != "plan":  # absent by default, so earlier rows and planners keep their ids
        out["condition"] = args.ldp_condition
    if getattr(args, "ldp_proprio_readout", "none") != "none":  # likewise
        out["proprio_readout"] = args.ldp_proprio_readout
    size = {name: getattr(args, f"ldp_{name}", getattr(LDPConfig, name)) for name in ("planner_hidden", "planner_depth")}
    if any(v != getattr(LDPConfig, k) for k, v in size.items()):  # likewise: only a resized planner names its size
        out.update(size)
    if (data := ldp_data(args, task)) is not None:  # name and size: another dataset is another planner and row
        out["data"] = data_tag(data)
    return out


def train_ldp_for(ckpt: Path, settings: dict[str, Any], wm_id: str, data: Path | None = None) -> Path:
    """Train (or reuse) the LDP planner + IDM in the world model's latents.

    The data is the world model's own training dataset, or ``data`` (``--ldp-data``; its token
    cache of the model's encoder at the default path, ``tcwm embed``). H_a (``execute``) is left
    out: the weights do not depend on it, and the row passes it at evaluation, so rows that differ
    only in H_a share one trained planner.
    """
    from agents.ldp import LDPConfig, train_ldp
    from tcwm_gym.world_model import load_world_model

    settings = {k: v for k, v in settings.items() if k != "execute"}
    # Named by the settings and the model, so a retrained model never reuses a stale planner.
    out = ckpt.parent / f"ldp-{header_digest(settings)}-{wm_id}"  # the rows' settings-id hash
    if not (out / "ldp.pt").exists():
        wm = load_world_model(ckpt, load_encoder=False)
        train = wm.header["train"]
        # The saved H_a is only the planner's default for `tcwm plan` (the rows pass theirs).
        cfg = LDPConfig(**{k: v for k, v in settings.items() if k != "data"},
                        execute=min(LDPConfig.execute, settings["horizon"]))
        dataset, cache = (train["dataset"], train.get("cache")) if data is None else (data, None)
        train_ldp(wm, dataset, cache, cfg, out=out, progress=False)
    return out


def keep_loss_curve(ldp_dir: Path, key: str) -> None:
    """Copy the LDP planner's training-loss curve next to the results (``ldp_curves/<key>_loss.*``)."""
    dest = common.RESULTS / "ldp_curves"
    dest.mkdir(parents=True, exist_ok=True)
    for ext in ("csv", "png"):
        if (ldp_dir / f"loss.{ext}").exists():
            shutil.copyfile(ldp_dir / f"loss.{ext}", dest / f"{key}_loss.{ext}")


def ldp_used(ldp_dir: Path) -> dict[str, Any]:
    """The LDP settings and training steps actually used, from the planner's own files."""
    from agents.ldp import LDPConfig

    cfg = json.loads((ldp_dir / "ldp.json").read_text())["config"]
    default = (LDPConfig.planner_hidden, LDPConfig.planner_depth)
    size = (cfg.get("planner_hidden", default[0]), cfg.get("planner_depth", default[1]))  # older planners: default
    metrics_path = ldp_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    return {"horizon": cfg["horizon"], "execute": cfg["execute"], "diffusion_steps": cfg["diffusion_steps"],
            "train_steps": metrics.get("steps", cfg["steps"]), "goal_image": cfg["goal_conditioned"],
            "demos": metrics.get("episodes", "?"), "condition": cfg.get("condition", "plan"),
            **({"proprio_readout": cfg["proprio_readout"]} if cfg.get("proprio_readout", "none") != "none" else {}),
            **({"planner_size": f"{size[0]}x{size[1]}"} if size != default else {}),
            "planner_loss": metrics.get("planner_loss", float("nan")),
            "idm_loss": metrics.get("idm_loss", float("nan"))}
