"""The paper's own checks on our models: A1 sensitivity, A2 geometry, A4 partial alignment, robustness.

Usage::

    python -m benchmarks.paper_checks [--tasks wall reacher lift] [--seeds 0 1]
        [--variants tcwm no_align dinowm] [--wm-runs runs/bench-wm/runs]

The models are the world-model benchmark's (``benchmarks.world_model`` trains them on the same
dataset, encoder and step budget: ``<wm-runs>/<task>/<variant>-s<seed>/best.safetensors``);
each is evaluated by ``tcwm eval --robustness`` (:func:`tcwm_gym.evaluation.evaluate.evaluate`)
on its held-out episodes into ``<run>/eval-checks``. One row per (task, variant, seed) is kept
under ``benchmarks/results/paper_checks_runs/``; the table ``benchmarks/results/paper_checks.{csv,md}``
has one line per (task, metric), mean ± std over seeds per variant, and the paper's numbers in
a separate column: they come from another setup (Lift, DINOv2 ViT-S/14 at 224 px, d_z = 256,
d_s = 64, the paper's data and training) and are shown next to ours, never mixed into them.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Any, Sequence

from benchmarks.common import group_rows, keep_row, kept_row, kept_rows, mean_std, rank, stamp, write_results

NAME = "paper_checks"
VARIANTS = ("tcwm", "no_align", "dinowm")
"""TC-WM, its w/o-L_align ablation (A4's comparison) and DINO-WM (the robustness comparison)."""
PAPER_SETUP = "Lift; DINOv2 ViT-S/14 224 px, d_z 256 / d_s 64; the paper's data and training"
PAPER_COLUMN = "paper (another setup: Lift only)"

METRICS: tuple[tuple[str, str, int], ...] = (
    ("a1_median", "A1 ‖Δx‖/‖Δz‖, median", 3),
    ("a1_p5", "A1 ‖Δx‖/‖Δz‖, 5th percentile", 3),
    ("a1_p95", "A1 ‖Δx‖/‖Δz‖, 95th percentile", 3),
    ("a1_zero_dz_fraction", "A1 pairs with Δx but no Δz (fraction)", 3),
    ("a2_spearman", "A2 Spearman of pairwise distances", 3),
    ("a2_pearson", "A2 Pearson of pairwise distances", 3),
    ("a4_zs_r2", "A4 R² z^s -> s^p", 3),
    ("a4_zc_r2", "A4 R² z^c -> s^p", 3),
    ("a4_zs_r2_per_dim", "A4 R² per dim, z^s", 4),
    ("a4_zc_r2_per_dim", "A4 R² per dim, z^c", 4),
    ("a4_per_dim_ratio", "A4 per-dim R² ratio z^s / z^c", 2),
    ("rob_noise_ssim", "noise: relative change of decoded SSIM", 3),
    ("rob_noise_latent_nmse", "noise: relative change of latent NMSE", 3),
    ("rob_noise_proprio_r2", "noise: relative change of proprio R²", 3),
    ("rob_jitter_ssim", "jitter: relative change of decoded SSIM", 3),
    ("rob_jitter_latent_nmse", "jitter: relative change of latent NMSE", 3),
    ("rob_jitter_proprio_r2", "jitter: relative change of proprio R²", 3),
)
"""``(row key, label, digits)`` of every line of the table."""

PAPER: dict[str, str] = {
    "a1_median": "TC-WM 14.37",
    "a1_p5": "TC-WM 11.16",
    "a1_p95": "TC-WM 19.26",
    "a2_spearman": "TC-WM 0.910",
    "a2_pearson": "TC-WM 0.911",
    "a4_zs_r2": "TC-WM 0.592 ± 0.007; w/o L_align 0.534 ± 0.027",
    "a4_zc_r2": "TC-WM 0.680 ± 0.008",
    "a4_zs_r2_per_dim": "TC-WM 0.0093",
    "a4_zc_r2_per_dim": "TC-WM 0.0035",
    "rob_noise_ssim": "TC-WM -0.025; DINO-WM -0.048 (reported as -2.5 % / -4.8 %)",
}
"""The paper's numbers (Appendix checks of A1-A4; robustness experiment), all on Lift."""


def checkpoint_of(wm_runs: Path, task: str, variant: str, seed: int) -> Path:
    """The world-model benchmark's checkpoint of ``(task, variant, seed)``.

    Raises:
        FileNotFoundError: it was not trained yet (the message says how to train it).
    """
    ckpt = Path(wm_runs) / task / f"{variant}-s{seed}" / "best.safetensors"
    if not ckpt.exists():
        raise FileNotFoundError(f"{ckpt} missing: run `python -m benchmarks.world_model --tasks {task} "
                                f"--variants {variant} --seeds {seed}` first")
    return ckpt


def checks_row(task: str, variant: str, seed: int, m: dict[str, Any]) -> dict[str, Any]:
    """One kept row from ``evaluate``'s metrics: the checks' numbers and what they were measured on."""
    c = m["checks"]
    a1, a2, a4 = c["a1_sensitivity"], c["a2_geometry"], c["a4_partial_alignment"]
    row: dict[str, Any] = {"task": task, "variant": variant, "seed": seed, "method": m["method"]}
    row.update({f"a1_{k}": a1[k] for k in ("median", "p5", "p95", "zero_dz_fraction", "pairs")})
    row.update({f"a2_{k}": a2[k] for k in ("spearman", "pearson", "pairs")})
    row.update(a4_zs_r2=a4["z_s_r2"], a4_zc_r2=a4["z_c_r2"], a4_zs_r2_per_dim=a4["z_s_r2_per_dim"],
               a4_zc_r2_per_dim=a4["z_c_r2_per_dim"], a4_per_dim_ratio=a4["per_dim_ratio"],
               a4_zs_dims=a4["z_s_dims"], a4_zs_source=m["probes"]["z_s_source"])
    for kind, changes in m["robustness"]["relative_change"].items():
        row.update({f"rob_{kind}_{metric}": v for metric, v in changes.items()})
    row["rob_clean_token_max_abs_diff"] = m["robustness"]["clean_token_max_abs_diff"]
    row.update(val_episodes=len(m["episodes"]["val"]), windows=m["windows"]["count"])
    return row


def run_one(task: str, variant: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate one benchmark checkpoint with the checks (a kept row is reused)."""
    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.world_model.checkpoint import read_header

    ckpt = checkpoint_of(args.wm_runs, task, variant, seed)
    head = read_header(ckpt)
    steps = int(head["train"].get("step", 0))
    key = f"{task}-{variant}-s{seed}-n{steps}"
    if (row := kept_row(NAME, key)) is not None:
        return row
    m = evaluate(ckpt, head["train"]["dataset"], cache=head["train"].get("cache"), out_dir=ckpt.parent / "eval-checks",
                 horizons=args.horizons, max_windows=args.max_windows, seed=seed, progress=False, robustness=True)
    enc = head["encoder"]
    encoder = f"{enc['name']}/{enc['layer']} {enc['input_size']}px"
    row = {**checks_row(task, variant, seed, m), "steps": steps, "encoder": encoder, "horizons": args.horizons,
           **stamp(seed, steps=steps, horizons=args.horizons, max_windows=args.max_windows, encoder=encoder,
                   d_z=head["model"]["d_z"], d_s=head["model"]["d_s"])}
    keep_row(NAME, key, row)
    return row


def row_order(row: dict[str, Any]) -> tuple:
    """Kept-row order: task (registry order), variant, seed."""
    from tcwm_gym.tasks import TASKS

    return rank(row["task"], list(TASKS)), rank(row["variant"], list(VARIANTS)), row["seed"]


def table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (task, metric): mean ± std over seeds per variant, then the paper's number (Lift)."""
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    by = group_rows(rows, "task", "variant")
    out = []
    for task in dict.fromkeys(r["task"] for r in rows):
        for key, label, digits in METRICS:
            line: dict[str, Any] = {"task": task, "metric": label}
            for v in variants:
                line[v] = mean_std((r.get(key, float("nan")) for r in by.get((task, v), [])), digits=digits)
            line[PAPER_COLUMN] = PAPER.get(key, "") if task == "lift" else ""
            out.append(line)
    return out


def write_table(rows: list[dict[str, Any]]) -> tuple[Path, Path]:
    """Write ``results/paper_checks.{csv,md}`` from the kept rows."""
    def values(key: str) -> str:
        return ", ".join(str(v) for v in sorted({r.get(key) for r in rows}, key=str))

    notes = (f"Our models: the world-model benchmark's checkpoints (encoder {values('encoder')}, optimiser steps "
             f"{values('steps')}), evaluated on their held-out episodes by `tcwm eval --robustness`; "
             "mean ± sample std over seeds (n = seeds). A1 uses pairs of frames one model step apart, A2 every "
             "pair of 64 seeded frames, both on the patch-pooled frozen embedding and latent; A4 is the by-episode "
             "5-fold ridge (alpha 1) R² to proprio, z^s being the selected task dims (w/o L_align: the first d_s "
             "dims); robustness is (perturbed - clean) / |clean| of the mean over horizons 1 to "
             f"{values('horizons')} (model steps), noise sigma 0.1, "
             f"colour jitter gain U[0.8, 1.2] and offset N(0, 0.05). The last column is the paper's ({PAPER_SETUP}): "
             "another setup, for orientation only.")
    return write_results(NAME, table(rows), "The paper's checks (A1, A2, A4, robustness) on our models", notes=notes)


def main(argv: Sequence[str] | None = None) -> None:
    """Evaluate every requested checkpoint, then rebuild the table from all kept rows."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["wall", "reacher", "lift"], help="one task per family")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS, help="models checked")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="training seeds")
    p.add_argument("--wm-runs", type=Path, default=Path("runs/bench-wm/runs"),
                   help="run folders of `python -m benchmarks.world_model`")
    p.add_argument("--horizons", type=int, default=10, help="open-loop horizons 1..K of the rollouts")
    p.add_argument("--max-windows", type=int, default=256, help="held-out rollout windows per model")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)  # a second busy process makes 2-thread torch far slower on 2 cores
    for task in args.tasks:
        for seed in args.seeds:
            for variant in args.variants:
                row = run_one(task, variant, seed, args)
                logging.info("%s", {k: row[k] for k in ("task", "variant", "seed", "a1_median", "a2_spearman")})
                write_table(kept_rows(NAME, order=row_order))  # every kept row, current after each model


if __name__ == "__main__":
    main()
