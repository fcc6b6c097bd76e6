"""``tcwm tasks | collect | merge | info | embed``: the data side of the pipeline."""

from __future__ import annotations

import argparse
import json
import os

from tcwm_gym.config import add_config_args, config_from_args

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the data subcommands to the ``tcwm`` parser."""
    from tcwm_gym.data.collect import CollectConfig
    from tcwm_gym.encoders.onnx_backend import BACKENDS
    from tcwm_gym.tasks import task_names

    p = sub.add_parser("tasks", help="list the nine tasks with their dimensions and data recipe")
    p.add_argument("--json", action="store_true", help="print JSON lines instead of a table")
    p.set_defaults(func=cmd_tasks)

    p = sub.add_parser("collect", help="collect an offline dataset with a behaviour policy")
    p.add_argument("task", choices=task_names(), help="task id")
    add_config_args(p, CollectConfig, skip=("task", "policy_kwargs"))
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("merge", help="merge datasets of one task (collected with different seeds) into one file")
    p.add_argument("paths", nargs="+", help="two or more dataset .h5 files, merged in this order")
    p.add_argument("--out", required=True, help="merged dataset path")
    p.set_defaults(func=cmd_merge)

    p = sub.add_parser("info", help="print a one-line JSON summary of a dataset")
    p.add_argument("path", help="dataset .h5 file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("embed", help="precompute and cache frozen-encoder patch tokens of a dataset")
    p.add_argument("path", help="dataset .h5 file")
    p.add_argument("--encoder", default="efficientnet-lite0", help="encoder id (see `tcwm encoders`)")
    p.add_argument("--encoder-path", default=None, help="local weights file/folder for the encoder")
    p.add_argument("--backend", choices=BACKENDS, default="torch",
                   help="runtime of the encoder: torch, or onnxruntime (same tokens to ~1e-5, faster on CPU)")
    p.add_argument("--out", default=None, help="cache path (default: <dataset>.<encoder>.emb.h5)")
    p.add_argument("--batch-size", type=int, default=64, help="frames per encoder call")
    p.add_argument("--threads", type=int, default=None, help="encoder threads, torch and onnxruntime alike (default: torch's own)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_embed)

    p = sub.add_parser("encoders", help="list the frozen encoders")
    p.set_defaults(func=cmd_encoders)


def cmd_tasks(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from tcwm_gym.tasks import task_names, task_spec

    rows = []
    for name in task_names():
        s = task_spec(name)
        rows.append({"task": name, "family": s.family, "action_dim": s.action_dim, "proprio_dim": s.proprio_dim,
                     "state_dim": s.state_dim, "image_size": s.image_size, "max_steps": s.max_steps,
                     "policy": s.default_policy, "recipe": s.recipe})
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    table = Table(title="tcwm-gym tasks")
    for col in ("task", "family", "action", "proprio", "state", "image", "steps", "policy", "recipe"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r["task"], r["family"], str(r["action_dim"]), str(r["proprio_dim"]), str(r["state_dim"]),
                      f"{r['image_size']}px", str(r["max_steps"]), r["policy"], r["recipe"])
    Console(width=160).print(table)
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    from tcwm_gym.data.collect import CollectConfig, collect

    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = config_from_args(CollectConfig, args, task=args.task)
    path = collect(cfg, progress=not args.no_progress)
    from tcwm_gym.data import OfflineDataset

    with OfflineDataset(path) as ds:
        print(json.dumps({"path": str(path), **ds.summary()}))
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from tcwm_gym.data import OfflineDataset
    from tcwm_gym.data.merge import merge_datasets

    path = merge_datasets(args.paths, args.out)
    with OfflineDataset(path) as ds:
        print(json.dumps({"path": str(path), **ds.summary()}))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from tcwm_gym.data import OfflineDataset

    with OfflineDataset(args.path) as ds:
        print(json.dumps(ds.summary()))
    return 0


def cmd_embed(args: argparse.Namespace) -> int:
    import torch

    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder, weights_kwargs

    if args.threads:
        torch.set_num_threads(args.threads)
    encoder = load_encoder(args.encoder, backend=args.backend, **weights_kwargs(args.encoder, args.encoder_path))
    out = embed_dataset(args.path, encoder, out=args.out, batch_size=args.batch_size, progress=not args.no_progress)
    print(json.dumps({"path": str(out), "encoder": encoder.info.to_dict()}))
    return 0


def cmd_encoders(args: argparse.Namespace) -> int:
    from tcwm_gym.encoders import describe_encoder, encoder_names

    for name in encoder_names():
        print(json.dumps(describe_encoder(name).to_dict()))
    return 0
