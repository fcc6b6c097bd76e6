"""Recipe trials: trained-and-evaluated runs that differ in one recipe setting, side by side.

Usage::

    python -m benchmarks.recipe_trials --runs runs/defaults/can/run_pe16 runs/exp/can_pe48 \\
        --labels proprio_emb_16 proprio_emb_48 [--note "why these runs"]

Each run folder is one ``tcwm train`` run followed by ``tcwm eval RUN/best.safetensors DATASET
--out RUN/eval``. A row per run gives the settings a recipe chooses (steps, LR, frameskip, proprio
embedding width, d_z, d_s), the dataset size, the run's provenance (commit, minutes, load) and its
held-out numbers: the ridge read of proprio from the *encoded* latent (the ceiling any prediction
can reach with that latent), latent NMSE and proprio R² from the predicted latent at h = 1 / 5,
and the z^s block. Rows are kept by task and label in ``results/recipe_trials_runs/``, so later
trials add to the table (``results/recipe_trials.{csv,md}``), which is what a recipe change in
``tcwm_gym/defaults.py`` points at.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks.common import keep_row, kept_rows, write_results

COLUMNS = ["task", "label", "steps", "lr", "frameskip", "proprio_emb_dim", "d_z", "d_s", "episodes", "frames",
           "probe_r2_proprio_encoded", "nmse_h1", "nmse_h5", "r2_h1", "r2_h5", "zs_dims", "minutes", "load1",
           "run_commit", "date", "run", "note"]


def row_of(run: Path, label: str, note: str = "") -> dict[str, Any]:
    """One row from a run folder (``best.json`` header + ``eval/metrics.json``).

    Raises:
        FileNotFoundError: the run has no header or no evaluation (the message names the command).
    """
    header, metrics = run / "best.json", run / "eval" / "metrics.json"
    for path, fix in ((header, "tcwm train"), (metrics, f"tcwm eval {run}/best.safetensors DATASET --out {run}/eval")):
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing; run `{fix}` first")
    head, m = json.loads(header.read_text()), json.loads(metrics.read_text())
    tr, model, s = head.get("train", {}), head.get("model", {}), m["summary"]
    size = tr.get("dataset_size", {})
    return {"task": head["task"], "label": label, "steps": tr.get("steps"), "lr": tr.get("lr"),
            "frameskip": model.get("frameskip"), "proprio_emb_dim": model.get("proprio_emb_dim"),
            "d_z": model.get("d_z"), "d_s": model.get("d_s"), "episodes": size.get("episodes"),
            "frames": size.get("frames"), "probe_r2_proprio_encoded": s["probe_r2"]["proprio"],
            "nmse_h1": s["latent_nmse_h1"], "nmse_h5": s["latent_nmse_h5"], "r2_h1": s["state_r2_proprio_h1"],
            "r2_h5": s["state_r2_proprio_h5"], "zs_dims": s["a4_partial_alignment"]["z_s_dims"],
            "minutes": tr.get("minutes"), "load1": tr.get("load1"), "run_commit": tr.get("commit"),
            "date": tr.get("date"), "run": str(run), "note": note}


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Add the given runs' rows and rewrite the table; returns every kept row."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True, help="run folders (each with best.json and eval/)")
    p.add_argument("--labels", nargs="+", required=True, help="one label per run (the setting that differs)")
    p.add_argument("--note", default="", help="why these runs (kept in every row)")
    args = p.parse_args(argv)
    if len(args.labels) != len(args.runs):
        p.error(f"give one --labels entry per run: {len(args.runs)} runs, {len(args.labels)} labels")
    for run, label in zip(args.runs, args.labels):
        row = row_of(Path(run), label, args.note)
        keep_row("recipe_trials", f"{row['task']}-{label}", row)
    rows = kept_rows("recipe_trials", order=lambda r: (r["task"], r["label"]))
    write_results("recipe_trials", rows, "Recipe trials: one setting varied, held-out numbers side by side",
                  notes="probe_r2_proprio_encoded: ridge R² of proprio from the encoded held-out latent (the "
                        "ceiling for a read from predicted latents); nmse / r2 at h = 1 and 5 model steps from "
                        "the predicted latent, as in checkpoints.md. minutes / load1 / run_commit / date: the "
                        "run's own header.", columns=COLUMNS)
    return rows


if __name__ == "__main__":
    main()
