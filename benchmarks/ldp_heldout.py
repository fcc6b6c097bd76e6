"""Does a trained LDP planner generalise? Its denoising losses on its training demos and on unseen ones.

Usage::

    python -m benchmarks.ldp_heldout --planner runs/shipped/lift/tcwm-s0/ldp-... \\
        --checkpoint runs/shipped/lift/tcwm-s0/best.safetensors \\
        --data train=runs/defaults/lift/lift.h5 heldout=runs/ldp_data/lift_s1.h5

For each ``ROLE=PATH`` it scores the planner and IDM with :func:`agents.ldp_heldout.denoising_losses`
(the training estimator, fixed seed, the planner's own standardisation) and keeps one row per
(planner, dataset) in ``results/ldp_heldout_runs/``; ``ldp_heldout.{csv,md}`` is rebuilt from all
kept rows. Held-out data must be episodes the planner never saw, e.g. a collection with another
``--seed`` (episode seeds are checked against the training data, which ``--data train=`` names).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from benchmarks.common import keep_row, kept_rows, named_paths, stamp, write_results
from benchmarks.planning_ldp import ldp_used

__all__ = ["episode_seeds", "score", "main"]

log = logging.getLogger(__name__)


def episode_seeds(path: Path) -> set[int]:
    """The episode seeds of a dataset (to check that held-out data is held out)."""
    from tcwm_gym.data import OfflineDataset

    with OfflineDataset(path) as ds:
        return {ds.episode_attrs(i)["seed"] for i in range(len(ds))}


def score(planner: Path, checkpoint: Path, data: dict[str, Path], draws: int = 4, seed: int = 0) -> list[dict[str, Any]]:
    """Rows of the planner's losses on each named dataset (``role -> path``), kept as they finish.

    Raises:
        ValueError: a dataset other than ``train`` shares episode seeds with ``train``.
    """
    from agents.ldp import LDPAgent
    from agents.ldp_heldout import denoising_losses
    from tcwm_gym.world_model import load_world_model

    if "train" in data:
        train_seeds = episode_seeds(data["train"])
        for role, path in data.items():
            if role != "train" and (shared := train_seeds & episode_seeds(path)):
                raise ValueError(f"{path} shares {len(shared)} episode seeds with the training data "
                                 f"{data['train']}: it is not held out; collect it with another --seed")
    wm = load_world_model(checkpoint, load_encoder=False)
    agent = LDPAgent.load(planner, wm)
    used = ldp_used(planner)
    rows = []
    for role, path in data.items():
        losses = denoising_losses(agent, path, draws=draws, seed=seed)
        row = {"task": wm.task, "planner": planner.name, "condition": used["condition"],
               "goal_image": used["goal_image"], "demos": used["demos"], "train_steps": used["train_steps"],
               "loss_csv_end": used["planner_loss"], "role": role, "dataset": Path(path).name, **losses,
               **stamp(seed, draws=draws, planner=str(planner), checkpoint=str(checkpoint), dataset=str(path))}
        keep_row("ldp_heldout", f"{planner.name}-{role}-{Path(path).stem}", row)
        log.info("%s on %s (%s): planner %.4f, IDM %.4f", planner.name, role, path, losses["planner_loss"],
                 losses["idm_loss"])
        rows.append(row)
    return rows


def write_tables() -> None:
    """``ldp_heldout.{csv,md}`` from every kept row."""
    cols = ["task", "planner", "condition", "goal_image", "demos", "train_steps", "loss_csv_end", "role", "dataset",
            "episodes", "windows", "pairs", "planner_loss", "idm_loss", "draws", "machine", "seed", "commit",
            "settings"]
    write_results("ldp_heldout", kept_rows("ldp_heldout"), "LDP denoising losses on training and held-out demos",
                  notes="planner_loss / idm_loss: mean MSE of the predicted to the true noise over every window "
                        "(pair) of the dataset, uniform DDPM timesteps, `draws` noise draws each, the planner's "
                        "own standardisation; loss_csv_end: the training loss at the end of its loss.csv (last "
                        "batches). A held-out loss far above the training one means the planner memorises.",
                  columns=cols)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--planner", required=True, help="trained LDP folder (ldp.pt / ldp.json)")
    p.add_argument("--checkpoint", required=True, help="its world model's checkpoint")
    p.add_argument("--data", nargs="+", required=True, metavar="ROLE=PATH",
                   help="datasets to score, e.g. train=data/lift.h5 heldout=runs/ldp_data/lift_s1.h5")
    p.add_argument("--draws", type=int, default=4, help="noise draws per window")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    data = named_paths(args.data, "--data", "ROLE=PATH", "heldout=runs/ldp_data/lift_s1.h5")
    score(Path(args.planner), Path(args.checkpoint), data, draws=args.draws, seed=args.seed)
    write_tables()


if __name__ == "__main__":
    main()
