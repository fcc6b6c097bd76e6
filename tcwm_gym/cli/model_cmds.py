"""``tcwm train | eval``: the world-model side of the pipeline."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

from tcwm_gym.config import add_config_args, config_from_args

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the world-model subcommands to the ``tcwm`` parser."""
    from tcwm_gym.world_model.config import ModelConfig
    from tcwm_gym.world_model.train import TrainConfig

    p = sub.add_parser("train", help="train a TC-WM (or baseline) world model on cached embeddings",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("dataset", help="dataset .h5 (run `tcwm embed` on it first)")
    g = p.add_argument_group("training")
    add_config_args(g, TrainConfig, skip=("dataset",))
    g = p.add_argument_group("model (override the profile)")
    add_config_args(g, ModelConfig)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval", help="held-out evaluation of a checkpoint: rollouts, probes, the paper's checks, figures")
    p.add_argument("checkpoint", help="checkpoint .safetensors")
    p.add_argument("dataset", help="the dataset it was trained on (validation episodes are used)")
    p.add_argument("--cache", default=None, help="token cache (default: <dataset>.<encoder>.emb.h5)")
    p.add_argument("--out", default=None, help="output folder (default: <checkpoint dir>/eval)")
    p.add_argument("--horizons", type=int, default=10, help="open-loop horizons 1..K (model steps)")
    p.add_argument("--max-windows", type=int, default=256, help="validation windows evaluated")
    p.add_argument("--seed", type=int, default=0, help="seed of the window, probe and check samples and perturbations")
    p.add_argument("--robustness", action="store_true",
                   help="also roll out from noisy / colour-jittered input frames (loads the checkpoint's encoder)")
    p.add_argument("--encoder-path", default=None,
                   help="with --robustness: local weights of the checkpoint's encoder (DINOv2 folder or .pth)")
    p.add_argument("--no-figures", action="store_true", help="write metrics.json and the CSVs only")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_eval)

    from agents.plan_eval import PlanEvalConfig

    p = sub.add_parser("plan", help="goal-reaching evaluation with CEM-MPC or latent diffusion planning")
    p.add_argument("checkpoint", help="checkpoint .safetensors")
    add_config_args(p, PlanEvalConfig, skip=("checkpoint",))
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_plan)

    from agents.ldp import LDPConfig

    p = sub.add_parser("train-ldp", help="train a latent diffusion planner + inverse dynamics on a checkpoint's latents")
    p.add_argument("checkpoint", help="world-model checkpoint .safetensors")
    p.add_argument("dataset", help="dataset (successful episodes are used) with its token cache")
    p.add_argument("--out", required=True, help="folder for ldp.pt / ldp.json / metrics.json")
    p.add_argument("--cache", default=None, help="token cache (default: <dataset>.<encoder>.emb.h5)")
    add_config_args(p, LDPConfig, skip=("device",))
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_train_ldp)

    from tcwm_gym.defaults import RECIPES

    p = sub.add_parser("build-default", help="rebuild a task's shipped default checkpoint (collect, embed, train, eval)")
    p.add_argument("task", choices=list(RECIPES), help="task id")
    p.add_argument("--work-dir", default="runs/defaults", help="where the dataset, cache and run are kept")
    p.add_argument("--seed", type=int, default=0, help="seed of data, split and training")
    p.add_argument("--out", default=None, help="destination (default: the package's assets/checkpoints/<task>.safetensors)")
    p.add_argument("--episodes", type=int, default=None, help="override the recipe's episode count")
    p.add_argument("--steps", type=int, default=None, help="override the recipe's optimiser steps")
    p.add_argument("--policy", default=None, help="override the recipe's behaviour policy (see `tcwm collect --help`)")
    p.add_argument("--substeps", type=int, default=None,
                   help="PointMaze: MuJoCo steps per env step of the data (5 = DINO-WM's maze)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.set_defaults(func=cmd_build_default)


def cmd_train(args: argparse.Namespace) -> int:
    from tcwm_gym.world_model.config import ModelConfig
    from tcwm_gym.world_model.train import TrainConfig, train

    cfg = config_from_args(TrainConfig, args, dataset=args.dataset)
    given = {f.name for f in dataclasses.fields(ModelConfig)} & set(vars(args))
    overrides = {k: getattr(args, k) for k in given}
    summary = train(cfg, overrides, progress=not args.no_progress)
    print(json.dumps(summary, default=str))
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from tcwm_gym.evaluation.evaluate import evaluate

    os.environ.setdefault("MPLBACKEND", "Agg")
    metrics = evaluate(args.checkpoint, args.dataset, cache=args.cache, out_dir=args.out, horizons=args.horizons,
                       max_windows=args.max_windows, seed=args.seed, progress=not args.no_progress,
                       figures=not args.no_figures, robustness=args.robustness, encoder_path=args.encoder_path)
    print(json.dumps({k: metrics[k] for k in ("out_dir", "summary") if k in metrics}, default=str))
    return 0


def cmd_build_default(args: argparse.Namespace) -> int:
    from tcwm_gym.defaults import build_default

    os.environ.setdefault("MPLBACKEND", "Agg")
    over = {k: v for k, v in (("episodes", args.episodes), ("steps", args.steps), ("policy", args.policy),
                              ("substeps", args.substeps)) if v is not None}
    res = build_default(args.task, work_dir=args.work_dir, seed=args.seed, out=args.out,
                        progress=not args.no_progress, **over)
    print(json.dumps(res, default=str))
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from agents.plan_eval import PlanEvalConfig, run_plan_eval

    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = config_from_args(PlanEvalConfig, args, checkpoint=args.checkpoint)
    summary = run_plan_eval(cfg, progress=not args.no_progress)
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}))
    return 0


def cmd_train_ldp(args: argparse.Namespace) -> int:
    from agents.ldp import LDPConfig, train_ldp
    from tcwm_gym.world_model import load_world_model

    cfg = config_from_args(LDPConfig, args)
    wm = load_world_model(args.checkpoint, load_encoder=False)
    metrics = train_ldp(wm, args.dataset, args.cache, cfg, out=args.out, progress=not args.no_progress)
    print(json.dumps({"out": args.out, **{k: v for k, v in metrics.items() if isinstance(v, (int, float, str))}}))
    return 0
