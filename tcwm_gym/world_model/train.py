"""``tcwm train``: fit a world model on cached embeddings, with resume and validation.

The budget is a number of optimiser steps (``--steps``): the trainer makes as many passes
over the training windows as it takes, and the learning-rate schedule (linear warm-up, then
cosine) spans exactly that budget. ``--max-minutes`` is only a safety stop; a run it cuts
says so in the log and in the checkpoint header (``train.schedule_cut``).

The run directory holds::

    config.json          the full training + model config
    log.csv              one row per logged step (every loss term) and per validation
                         (also as TensorBoard scalars with --tensorboard DIR)
    last.safetensors     checkpoint after every validation (atomic)
    best.safetensors     checkpoint with the lowest validation loss
    train_state.pt       optimiser, step and RNG states for --resume

The batches of pass ``p`` are shuffled by an RNG seeded with ``(seed, p)`` and the pass and
position are derived from the step, so a resumed run visits exactly the batches an
uninterrupted one would.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

import tcwm_gym
from tcwm_gym.data.dataset import OfflineDataset, episode_split
from tcwm_gym.data.embed import EmbeddingCache, embedding_path
from tcwm_gym.world_model.checkpoint import save_checkpoint
from tcwm_gym.world_model.distributed import LossModule, init_distributed, is_main
from tcwm_gym.world_model.config import ModelConfig, get_profile
from tcwm_gym.world_model.model import WorldModel
from tcwm_gym.world_model.tensorboard import ScalarLog, require_tensorboard
from tcwm_gym.world_model.train_config import TrainConfig
from tcwm_gym.world_model.windows import Normalizer, WindowSampler, load_episodes
from tcwm_gym.atomic import atomic_path
from tcwm_gym.provenance import provenance

__all__ = ["TrainConfig", "Trainer", "train"]

log = logging.getLogger(__name__)


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class Trainer:
    """Holds data, model, optimiser and schedule of one training run."""

    def __init__(self, cfg: TrainConfig, model_cfg: ModelConfig) -> None:
        self.cfg, self.mcfg = cfg, model_cfg
        if cfg.tensorboard:
            require_tensorboard()  # fail before any data is read, not at the first log row
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.device = _device(cfg.device)
        self.dist = init_distributed(self.device)
        if self.dist.enabled and self.device.type == "cuda":
            self.device = torch.device("cuda", self.dist.local_rank)
        self.main = is_main(self.dist)
        self.ds = OfflineDataset(cfg.dataset)
        cache_path = cfg.cache or embedding_path(cfg.dataset, cfg.encoder)
        self.cache = EmbeddingCache(cache_path, dataset=self.ds)
        self.out = Path(cfg.out or f"runs/{self.ds.task}-{model_cfg.method}-s{cfg.seed}")
        self.out.mkdir(parents=True, exist_ok=True)
        self.train_idx, self.val_idx = episode_split(len(self.ds), cfg.val_fraction, cfg.seed)
        if len(self.val_idx) == 0:
            raise ValueError("validation split is empty: collect >= 2 episodes or raise --val-fraction")
        train_eps = load_episodes(self.ds, self.cache, self.train_idx)
        val_eps = load_episodes(self.ds, self.cache, self.val_idx)
        # Normalisation statistics come from the training episodes only.
        self.proprio_norm = Normalizer.fit(np.concatenate([e.proprio for e in train_eps]))
        self.action_norm = Normalizer.fit(np.concatenate([e.actions for e in train_eps]))
        h, fs = model_cfg.num_hist, model_cfg.frameskip
        self.train_windows = WindowSampler(train_eps, h, fs, self.proprio_norm, self.action_norm)
        self.val_windows = WindowSampler(val_eps, h, fs, self.proprio_norm, self.action_norm)
        torch.manual_seed(cfg.seed)
        self.model = WorldModel(model_cfg, token_dim=self.cache.dim, num_tokens=self.cache.num_tokens,
                                proprio_dim=self.ds.proprio_dim, action_dim=self.ds.action_dim).to(self.device)
        self.loss_fn: torch.nn.Module = LossModule(self.model)
        if self.dist.enabled:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.loss_fn = DistributedDataParallel(self.loss_fn, device_ids=ids)
        params = [p for p in self.model.parameters() if p.requires_grad]
        self.opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        # Batches of one pass over the training windows on this rank.
        self.per_pass = (len(self.train_windows) // cfg.batch_size) // self.dist.world_size or 1
        self.total_steps = cfg.steps
        self.step, self.best_val = 0, math.inf
        self.minutes = 0.0  # training wall time, summed over resumed segments
        self.schedule_cut = False
        self.history: list[dict[str, Any]] = []

    # -- schedule --------------------------------------------------------------
    @property
    def passes(self) -> float:
        """Passes over the training windows done so far."""
        return self.step / self.per_pass

    def lr_at(self, step: int) -> float:
        """Linear warm-up over ``warmup * steps``, then cosine decay to 0 at exactly ``steps``."""
        warm = max(1, round(self.total_steps * self.cfg.warmup))
        if step < warm:
            return self.cfg.lr * (step + 1) / warm
        frac = (step - warm) / max(1, self.total_steps - warm)
        return self.cfg.lr * 0.5 * (1 + math.cos(math.pi * min(1.0, frac)))

    # -- header ----------------------------------------------------------------
    def header(self, metrics: dict[str, Any] | None = None) -> dict[str, Any]:
        return {
            "version": tcwm_gym.__version__,
            "task": self.ds.task,
            "model": dataclasses.asdict(self.mcfg),
            "encoder": self.cache.encoder_info,
            "token_dim": self.cache.dim,
            "num_tokens": self.cache.num_tokens,
            "proprio_dim": self.ds.proprio_dim,
            "action_dim": self.ds.action_dim,
            "proprio_norm": self.proprio_norm.to_dict(),
            "action_norm": self.action_norm.to_dict(),
            "image_size": int(self.ds.image_shape[0]),
            "task_dims": self.model.task_dims().tolist() if self.mcfg.method == "tcwm" and self.mcfg.use_align else [],
            "train": {**dataclasses.asdict(self.cfg), "step": self.step, "passes": round(self.passes, 3),
                      "schedule_cut": self.schedule_cut, "minutes": round(self.minutes, 2),
                      **provenance(), "dataset_size": self.dataset_size(),
                      "train_episodes": self.train_idx.tolist(), "val_episodes": self.val_idx.tolist(),
                      "dataset_meta": {k: self.ds.meta.get(k) for k in ("task", "policy", "seed", "version")}},
            "metrics": metrics or {},
            # the simulator options the data was collected with (PointMaze substeps), so envs built for
            # this model step as its data did; absent for the defaults
            **({"task_options": dict(self.ds.meta["task_options"])} if self.ds.meta.get("task_options") else {}),
        }

    def dataset_size(self) -> dict[str, int]:
        """Episodes, frames and windows of the training and validation splits."""
        lengths = self.ds.lengths
        return {"episodes": int(len(self.ds)), "frames": int(lengths.sum()),
                "train_episodes": int(len(self.train_idx)), "val_episodes": int(len(self.val_idx)),
                "train_frames": int(lengths[self.train_idx].sum()), "val_frames": int(lengths[self.val_idx].sum()),
                "train_windows": int(len(self.train_windows)), "val_windows": int(len(self.val_windows))}

    # -- persistence -------------------------------------------------------------
    def save(self, val: dict[str, float]) -> None:
        if not self.main:
            return
        head = self.header({"val": val})
        save_checkpoint(self.out / "last.safetensors", self.model.state_dict(), head)
        if val["total"] < self.best_val:
            self.best_val = val["total"]
            save_checkpoint(self.out / "best.safetensors", self.model.state_dict(), head)
        state = {"step": self.step, "best_val": self.best_val, "opt": self.opt.state_dict(),
                 "minutes": self.minutes, "schedule_cut": self.schedule_cut,
                 "torch_rng": torch.get_rng_state(), "history": self.history}
        with atomic_path(self.out / "train_state.pt") as tmp:
            torch.save(state, tmp)

    def load(self) -> None:
        from tcwm_gym.world_model.checkpoint import read_checkpoint

        state_path = self.out / "train_state.pt"
        if not state_path.exists():
            raise FileNotFoundError(f"nothing to resume in {self.out} (no train_state.pt); drop --resume")
        from tcwm_gym.world_model.api import VIS_PREFIX

        weights, _ = read_checkpoint(self.out / "last.safetensors")
        # A finished run's checkpoints also hold the visualisation decoder, which is not part of the model.
        self.model.load_state_dict({k: v for k, v in weights.items() if not k.startswith(VIS_PREFIX)})
        st = torch.load(state_path, weights_only=False)
        self.opt.load_state_dict(st["opt"])
        self.step, self.best_val = st["step"], st["best_val"]
        self.minutes = st.get("minutes", 0.0)
        self.history = st["history"]
        torch.set_rng_state(st["torch_rng"])
        log.info("resumed %s at step %d of %d", self.out, self.step, self.total_steps)

    # -- loops -------------------------------------------------------------------
    def _to(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

    def _out_of_time(self, t_start: float) -> bool:
        """The --max-minutes decision, taken on rank 0 and shared so all ranks stop together."""
        stop = self.cfg.max_minutes is not None and (time.time() - t_start) / 60 > self.cfg.max_minutes
        if self.dist.enabled:
            import torch.distributed as dist

            flag = torch.tensor([float(stop)], device=self.device)
            dist.broadcast(flag, src=0)
            stop = bool(flag.item())
        return stop

    def _rank_batches(self, rng: np.random.Generator, skip: int = 0):
        """This rank's share of a pass's seeded batch order, after its first ``skip`` batches."""
        world = self.dist.world_size
        batches = self.train_windows.batches(self.cfg.batch_size, rng, start=skip * world)
        for j, batch in enumerate(batches):
            if j % world == self.dist.rank:
                yield batch

    @torch.no_grad()
    def _probe_sample(self) -> tuple[np.ndarray, np.ndarray]:
        """Pooled encoded latents and proprio of the last frame of fixed training windows."""
        rng = np.random.default_rng([self.cfg.seed, 20_000])  # the same training windows every time
        xs, ys = [], []
        for i, batch in enumerate(self.train_windows.batches(self.cfg.batch_size, rng, drop_last=False)):
            if i >= self.cfg.val_batches:
                break
            batch = self._to(batch)
            z = self.model.encode(batch["tokens"][:, -1:], batch["proprio"][:, -1:])[:, 0]
            xs.append(z.mean(-2).double().cpu().numpy())
            ys.append(batch["proprio"][:, -1].double().cpu().numpy())
        return np.concatenate(xs), np.concatenate(ys)

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        """Mean loss terms on fixed validation batches, plus ``nmse_h1`` and ``r2_h1``.

        ``nmse_h1`` is the held-out one-step latent error with a full history (the last frame of
        each window predicted from the ``num_hist`` before it) over the per-(patch, channel)
        variance of the encoded latents: the quantity ``tcwm eval`` reports as ``latent_nmse_h1``.
        ``r2_h1`` is the proprio R² read from those predicted latents by a ridge probe fitted on
        encoded *training* latents: ``tcwm eval``'s ``state_r2_proprio_h1`` on fewer frames, so its
        curve over steps shows where that number flattens.
        """
        from tcwm_gym.evaluation.probes import RidgeProbe, r2_score

        self.model.eval()
        probe = RidgeProbe.fit(*self._probe_sample())
        rng = np.random.default_rng([self.cfg.seed, 10_000])  # the same val batches every time
        sums: dict[str, float] = {}
        n, frames, sse, count = 0, 0, 0.0, 0
        z_sum = z_sq = None
        pred_pooled, proprio_next = [], []
        for i, batch in enumerate(self.val_windows.batches(self.cfg.batch_size, rng, drop_last=False)):
            if i >= self.cfg.val_batches:
                break
            batch = self._to(batch)
            _, terms = self.model.loss(batch)
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            n += 1
            z = self.model.encode(batch["tokens"], batch["proprio"])
            t = z.shape[1]
            pred = self.model.predict(z[:, :-1], batch["actions"][:, : t - 1])
            sse += float(((pred - z[:, -1]).double() ** 2).sum())
            count += pred.numel()
            pred_pooled.append(pred.mean(-2).double().cpu().numpy())
            proprio_next.append(batch["proprio"][:, -1].double().cpu().numpy())
            flat = z.flatten(0, 1).double()
            z_sum = flat.sum(0) if z_sum is None else z_sum + flat.sum(0)
            z_sq = (flat ** 2).sum(0) if z_sq is None else z_sq + (flat ** 2).sum(0)
            frames += flat.shape[0]
        self.model.train()
        out = {k: v / max(1, n) for k, v in sums.items()}
        if z_sum is not None and frames > 1:
            var = float((z_sq / frames - (z_sum / frames) ** 2).clamp_min(0).mean())
            out["nmse_h1"] = sse / count / var if var > 0 else float("nan")
        if pred_pooled:
            out["r2_h1"] = r2_score(np.concatenate(proprio_next), probe.predict(np.concatenate(pred_pooled)))
        return out

    def fit(self, progress: bool = True) -> dict[str, Any]:
        """Run (or continue) the optimiser to ``cfg.steps``, validating every ``cfg.val_every`` steps."""
        cfg = self.cfg
        log_path = self.out / ("log.csv" if self.main else f"log.rank{self.dist.rank}.csv")
        if self.main:
            (self.out / "config.json").write_text(json.dumps(
                {"train": dataclasses.asdict(cfg), "model": dataclasses.asdict(self.mcfg)}, indent=2))
        new_log = not log_path.exists() or self.step == 0
        # A resumed run appends under the header its log already has (an older log may lack a column).
        first = "" if new_log else _first_line(log_path)
        fields = first.split(",") if first else None
        write_header = new_log or fields is None
        fh = log_path.open("w" if new_log else "a", newline="")
        writer: csv.DictWriter | None = None
        scalars = ScalarLog(cfg.tensorboard if self.main else None, start_step=self.step)
        t_start, minutes0 = time.time(), self.minutes
        self.model.train()
        bar = tqdm(total=self.total_steps, initial=self.step, desc=f"train {self.mcfg.method}",
                   disable=not (progress and self.main))
        val: dict[str, float] = {}
        stop = False
        try:
            while self.step < self.total_steps and not stop:
                # Pass and position follow from the step alone, which makes --resume exact.
                p, offset = divmod(self.step, self.per_pass)
                rng = np.random.default_rng([cfg.seed, p])
                for j, batch in enumerate(self._rank_batches(rng, skip=offset)):
                    if offset + j >= self.per_pass or self.step >= self.total_steps:
                        break
                    terms = self._optimise(batch)
                    bar.update(1)
                    self.minutes = minutes0 + (time.time() - t_start) / 60
                    if self.step % cfg.log_every == 0:
                        row = {"split": "train", "passes": round(self.passes, 3), "step": self.step,
                               "minutes": round(self.minutes, 3), "lr": self.lr_at(self.step - 1), **terms}
                        bar.set_postfix({k: f"{v:.3g}" for k, v in terms.items()})
                        writer = writer or _csv_writer(fh, row, header=write_header, fields=fields)
                        writer.writerow(row)
                        scalars.add(row)
                    if self.step % cfg.val_every == 0 or self.step == self.total_steps:
                        val = self.validate()
                        row = {"split": "val", "passes": round(self.passes, 3), "step": self.step,
                               "minutes": round(self.minutes, 3), **val}
                        writer = writer or _csv_writer(fh, row, header=write_header, fields=fields)
                        writer.writerow(row)
                        scalars.add(row)
                        fh.flush()
                        self.history.append(row)
                        if self._out_of_time(t_start) and self.step < self.total_steps:
                            self.schedule_cut = stop = True
                            log.warning("--max-minutes: stopping at step %d of %d after %.1f min; the LR schedule "
                                        "was cut (header train.schedule_cut); --resume continues",
                                        self.step, self.total_steps, self.minutes)
                        self.save(val)
                        log.info("step %d: val %s", self.step, {k: round(v, 4) for k, v in val.items()})
                        if stop:
                            break
        finally:
            bar.close()
            fh.close()
            scalars.close()
        return {"out": str(self.out), "step": self.step, "steps": self.total_steps, "passes": self.passes,
                "schedule_cut": self.schedule_cut, "val": val, "best_val": self.best_val,
                "minutes": self.minutes, "params": self.model.num_parameters()}

    def _optimise(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """One optimiser step (with the scheduled LR and the proximal sparsity step); returns the terms."""
        for g in self.opt.param_groups:
            g["lr"] = self.lr_at(self.step)
        total, terms = self.loss_fn(self._to(batch))
        self.opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        self.opt.step()
        self.model.sparsity_step(self.lr_at(self.step))
        self.step += 1
        return {k: float(v) for k, v in terms.items()}


_LOG_FIELDS = ["split", "passes", "step", "minutes", "lr", "nmse_h1", "r2_h1", "total", "z_dyn", "s_dyn", "align", "rec",
               "bc"]


def _first_line(path: Path) -> str:
    """A file's first line without its newline (the header of a log), read without the rest."""
    with path.open(newline="") as fh:
        return fh.readline().rstrip("\r\n")


def _csv_writer(fh: Any, row: dict[str, Any], header: bool, fields: list[str] | None = None) -> csv.DictWriter:
    """A log writer; appending to an existing log keeps that log's columns (``fields``)."""
    fields = fields or _LOG_FIELDS + [k for k in row if k not in _LOG_FIELDS]
    w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
    if header:
        w.writeheader()
    return w


def train(cfg: TrainConfig, model_overrides: dict[str, Any] | None = None, progress: bool = True) -> dict[str, Any]:
    """Train (or resume) one world model; returns a summary with the run directory."""
    out = Path(cfg.out) if cfg.out else None
    if cfg.resume and out is not None and (out / "config.json").exists():
        # A resumed run keeps the model it was started with.
        saved = json.loads((out / "config.json").read_text())["model"]
        mcfg = ModelConfig(**saved)
    else:
        mcfg = get_profile(cfg.profile, **(model_overrides or {}))
    trainer = Trainer(cfg, mcfg)
    if cfg.resume:
        trainer.load()
    summary = trainer.fit(progress=progress)
    summary["world_size"] = trainer.dist.world_size
    if cfg.vis_steps > 0 and trainer.step >= trainer.total_steps and trainer.main:
        from tcwm_gym.evaluation.visual import train_visual_decoder

        ckpts = [trainer.out / n for n in ("last.safetensors", "best.safetensors") if (trainer.out / n).exists()]
        summary.update(train_visual_decoder(ckpts, cfg.dataset, trainer.cache.path, trainer.train_idx.tolist(),
                                            steps=cfg.vis_steps, seed=cfg.seed, progress=progress))
    return summary
