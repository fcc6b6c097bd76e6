"""``tcwm train``: fit a world model on cached embeddings, with resume and validation.

The run directory holds::

    config.json          the full training + model config
    log.csv              one row per logged step (every loss term) and per validation
    last.safetensors     checkpoint after every epoch (atomic)
    best.safetensors     checkpoint with the lowest validation loss
    train_state.pt       optimiser, schedule position and RNG states for --resume

Batches of epoch ``e`` are shuffled by an RNG seeded with ``(seed, e)``, so a resumed run
visits exactly the batches an uninterrupted one would.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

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
from tcwm_gym.world_model.windows import Normalizer, WindowSampler, load_episodes
from tcwm_gym.atomic import atomic_path

__all__ = ["TrainConfig", "Trainer", "train"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Options of ``tcwm train`` (model options are the ModelConfig fields)."""

    dataset: str
    """Dataset .h5 collected with `tcwm collect`."""
    encoder: str = "efficientnet-lite0"
    """Encoder whose cached tokens are used (run `tcwm embed` first)."""
    cache: str | None = None
    """Token cache path (default: <dataset>.<encoder>.emb.h5)."""
    profile: Literal["cpu", "paper"] = "cpu"
    """Model size profile; explicit model options override it."""
    out: str | None = None
    """Run directory (default: runs/<task>-<method>-s<seed>)."""
    seed: int = 0
    """Seed of the split, initialisation and batch order."""
    epochs: int = 10
    """Training epochs."""
    steps_per_epoch: int | None = 200
    """Cap on optimiser steps per epoch (None: one pass over all windows)."""
    batch_size: int = 64
    """Windows per batch."""
    lr: float = 5e-4
    """AdamW learning rate (cosine decay after a short warm-up)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    val_fraction: float = 0.15
    """Fraction of episodes held out for validation."""
    val_batches: int = 20
    """Validation batches per epoch."""
    log_every: int = 20
    """Log the loss terms every this many steps."""
    max_minutes: float | None = None
    """Stop (after the current epoch's checkpoint) when this wall time is exceeded."""
    threads: int | None = None
    """torch CPU threads (default: torch's own choice)."""
    device: str = "auto"
    """`auto` (CUDA when available), `cpu` or `cuda[:k]`."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint."""
    vis_steps: int = 300
    """Steps of the visualisation-only pixel decoder trained after the model (0: none)."""


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class Trainer:
    """Holds data, model, optimiser and schedule of one training run."""

    def __init__(self, cfg: TrainConfig, model_cfg: ModelConfig) -> None:
        self.cfg, self.mcfg = cfg, model_cfg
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
        per_epoch = (len(self.train_windows) // cfg.batch_size) // self.dist.world_size or 1
        self.steps_per_epoch = min(per_epoch, cfg.steps_per_epoch or per_epoch)
        self.total_steps = self.steps_per_epoch * cfg.epochs
        self.epoch, self.step, self.best_val = 0, 0, math.inf
        self.history: list[dict[str, Any]] = []

    # -- schedule --------------------------------------------------------------
    def lr_at(self, step: int) -> float:
        warm = max(1, self.total_steps // 20)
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
            "train": {**dataclasses.asdict(self.cfg), "epoch": self.epoch, "step": self.step,
                      "train_episodes": self.train_idx.tolist(), "val_episodes": self.val_idx.tolist(),
                      "dataset_meta": {k: self.ds.meta.get(k) for k in ("task", "policy", "seed", "version")}},
            "metrics": metrics or {},
        }

    # -- persistence -------------------------------------------------------------
    def save(self, val: dict[str, float]) -> None:
        if not self.main:
            return
        head = self.header({"val": val})
        save_checkpoint(self.out / "last.safetensors", self.model.state_dict(), head)
        if val["total"] < self.best_val:
            self.best_val = val["total"]
            save_checkpoint(self.out / "best.safetensors", self.model.state_dict(), head)
        state = {"epoch": self.epoch, "step": self.step, "best_val": self.best_val, "opt": self.opt.state_dict(),
                 "torch_rng": torch.get_rng_state(), "history": self.history}
        with atomic_path(self.out / "train_state.pt") as tmp:
            torch.save(state, tmp)

    def load(self) -> None:
        from tcwm_gym.world_model.checkpoint import read_checkpoint

        state_path = self.out / "train_state.pt"
        if not state_path.exists():
            raise FileNotFoundError(f"nothing to resume in {self.out} (no train_state.pt); drop --resume")
        weights, _ = read_checkpoint(self.out / "last.safetensors")
        self.model.load_state_dict(weights)
        st = torch.load(state_path, weights_only=False)
        self.opt.load_state_dict(st["opt"])
        self.epoch, self.step, self.best_val = st["epoch"], st["step"], st["best_val"]
        self.history = st["history"]
        torch.set_rng_state(st["torch_rng"])
        log.info("resumed %s at epoch %d, step %d", self.out, self.epoch, self.step)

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

    def _rank_batches(self, rng: np.random.Generator):
        """This rank's share of the epoch's seeded batch order (all batches on 1 process)."""
        for j, batch in enumerate(self.train_windows.batches(self.cfg.batch_size, rng)):
            if j % self.dist.world_size == self.dist.rank:
                yield batch

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        self.model.eval()
        rng = np.random.default_rng([self.cfg.seed, 10_000])  # the same val batches every epoch
        sums: dict[str, float] = {}
        n = 0
        for i, batch in enumerate(self.val_windows.batches(self.cfg.batch_size, rng, drop_last=False)):
            if i >= self.cfg.val_batches:
                break
            _, terms = self.model.loss(self._to(batch))
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            n += 1
        self.model.train()
        return {k: v / max(1, n) for k, v in sums.items()}

    def fit(self, progress: bool = True) -> dict[str, Any]:
        cfg = self.cfg
        log_path = self.out / ("log.csv" if self.main else f"log.rank{self.dist.rank}.csv")
        if self.main:
            (self.out / "config.json").write_text(json.dumps(
                {"train": dataclasses.asdict(cfg), "model": dataclasses.asdict(self.mcfg)}, indent=2))
        new_log = not log_path.exists() or self.step == 0
        fh = log_path.open("w" if new_log else "a", newline="")
        writer: csv.DictWriter | None = None
        t_start = time.time()
        self.model.train()
        bar = tqdm(total=self.total_steps, initial=self.step, desc=f"train {self.mcfg.method}",
                   disable=not (progress and self.main))
        val: dict[str, float] = {}
        try:
            while self.epoch < cfg.epochs:
                rng = np.random.default_rng([cfg.seed, self.epoch])
                for i, batch in enumerate(self._rank_batches(rng)):
                    if i >= self.steps_per_epoch:
                        break
                    for g in self.opt.param_groups:
                        g["lr"] = self.lr_at(self.step)
                    total, terms = self.loss_fn(self._to(batch))
                    self.opt.zero_grad(set_to_none=True)
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
                    self.opt.step()
                    self.step += 1
                    bar.update(1)
                    if self.step % cfg.log_every == 0:
                        row = {"split": "train", "epoch": self.epoch, "step": self.step,
                               **{k: float(v) for k, v in terms.items()}}
                        bar.set_postfix({k: f"{float(v):.3g}" for k, v in terms.items()})
                        writer = writer or _csv_writer(fh, row, header=new_log)
                        writer.writerow(row)
                self.epoch += 1
                val = self.validate()
                row = {"split": "val", "epoch": self.epoch, "step": self.step, **val}
                writer = writer or _csv_writer(fh, row, header=new_log)
                writer.writerow(row)
                fh.flush()
                self.history.append(row)
                self.save(val)
                log.info("epoch %d: val %s", self.epoch, {k: round(v, 4) for k, v in val.items()})
                if self._out_of_time(t_start):
                    log.warning("stopping after %.1f min (--max-minutes); --resume continues", (time.time() - t_start) / 60)
                    break
        finally:
            bar.close()
            fh.close()
        return {"out": str(self.out), "epoch": self.epoch, "step": self.step, "val": val,
                "best_val": self.best_val, "minutes": (time.time() - t_start) / 60,
                "params": self.model.num_parameters()}


_LOG_FIELDS = ["split", "epoch", "step", "total", "z_dyn", "s_dyn", "align", "rec", "l1", "bc"]


def _csv_writer(fh: Any, row: dict[str, Any], header: bool) -> csv.DictWriter:
    fields = _LOG_FIELDS + [k for k in row if k not in _LOG_FIELDS]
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
    if cfg.vis_steps > 0 and trainer.epoch >= cfg.epochs and trainer.main:
        from tcwm_gym.world_model.visual import train_visual_decoder

        ckpts = [trainer.out / n for n in ("last.safetensors", "best.safetensors") if (trainer.out / n).exists()]
        summary.update(train_visual_decoder(ckpts, cfg.dataset, trainer.cache.path, trainer.train_idx.tolist(),
                                            steps=cfg.vis_steps, seed=cfg.seed, progress=progress))
    return summary
