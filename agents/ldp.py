"""Latent diffusion planning (LDP, Xie et al. 2025) on a TC-WM latent space (paper §2.3, App. A.2).

A diffusion planner samples the next ``H_p`` latents from the current one (and the goal),
and a diffusion inverse-dynamics model decodes the action between each consecutive pair:
``z_now -> plan[0] -> plan[1] -> ...``. The agent executes the first ``H_a`` model steps
and replans (closed-loop receding horizon).

Latent choice: the planner works on the **pooled** latent by default, the mean of the
world model's per-patch latents, ``d = d_z`` (64 on the cpu profile). Flattening every
patch (16 x 64 per step) would make an MLP planner over ``H_p`` steps 16 times wider and
slow on a CPU. The task-centric block z^s (``latent="task"``, the L1-selected dims
of ``wm.task_dims``) is smaller still, but it is aligned with proprio, that is the robot,
so the object state that manipulation needs lives mostly in z^c. Pooled z keeps both.
Latents are standardised per dim with statistics from the training frames.

Conditioning: by default the planner is conditioned on the planned latent of the current
frame (and the goal). Pooling over patches blurs *where* the object is in the image, so
``condition="patches"`` conditions the planner on every patch of the current (and goal)
latent instead, flattened, while it still plans pooled latents for the IDM.

Example:
    >>> metrics = train_ldp(wm, "data/lift.h5", None, LDPConfig(), "runs/lift-ldp")   # doctest: +SKIP
    >>> agent = LDPAgent.load("runs/lift-ldp", wm)                                     # doctest: +SKIP
    >>> chunk = agent.act(wm.encode(frame, proprio), z_goal)       # (H_a, fs * A)     # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import Tensor

from agents.common import as_single, split_frameskip
from agents.diffusion import DDPMSchedule, InverseDynamics, LatentPlanner
from agents.ldp_data import CONDITIONS, READOUTS, LDPData, build_ldp_data, with_metric, with_readout
from agents.ldp_loss import write_loss_curve
from agents.train_state import load_train_state, save_train_state
from tcwm_gym.errors import CheckpointError
from tcwm_gym.world_model.windows import Normalizer
from tcwm_gym.atomic import atomic_path, write_text_atomic

__all__ = ["LDPConfig", "LDPAgent", "train_ldp", "medoid_index"]

log = logging.getLogger(__name__)

WEIGHTS, CONFIG = "ldp.pt", "ldp.json"
STATE = "train_state.pt"
"""The resumable training state, next to the outputs while training runs (removed when it completes)."""
SELECTIONS = ("medoid", "model")
"""How one of several sampled plans is chosen (:attr:`LDPConfig.plan_select`)."""


@dataclass(frozen=True)
class LDPConfig:
    """Settings of the latent diffusion planner, its inverse dynamics model and their training."""

    horizon: int = 8
    """Planned future latents H_p, in model steps (each = frameskip env steps)."""
    execute: int = 4
    """Model steps H_a executed before replanning."""
    diffusion_steps: int = 50
    """DDPM steps T of both diffusion models."""
    schedule: Literal["cosine", "linear"] = "cosine"
    """DDPM beta schedule."""
    latent: Literal["pooled", "task"] = "pooled"
    """Planning space: pooled z (mean over patches, all d_z dims) or task (its z^s dims, wm.task_dims)."""
    plan_samples: int = 1
    """Plans sampled per replanning; above 1 the medoid is executed (the plan with the least summed L2
    distance to the others), a choice made at evaluation like H_a."""
    plan_select: Literal["medoid", "model"] = "medoid"
    """Which of plan_samples plans runs: their medoid, or the one whose decoded actions the world model
    predicts to reach its executed latents most closely (model-checked; an evaluation choice)."""
    latent_clip: float = 5.0
    """Bound on the denoised latent estimate, in training std units (DDPM sample clipping)."""
    goal_conditioned: bool = True
    """Condition the planner on a goal latent (the episode's final frame, or a later frame with goal='future')."""
    goal: Literal["final", "future"] = "final"
    """Training goal of a window: the episode's final latent, or a uniformly drawn latent after the window."""
    proprio_readout: Literal["none", "append", "metric"] = "none"
    """Weigh the robot's own state in the plan: append a ridge readout of the standardised proprio (fitted on
    the planner's frames) to the pooled latent, or map the latent so distances add the readout's (metric)."""
    condition: Literal["plan", "patches"] = "plan"
    """Planner conditioning: the planned latent of the current frame, or all its patches flattened (N * d_z)."""
    planner_hidden: int = 512
    """Width of the planner's residual MLP."""
    planner_depth: int = 3
    """Residual FiLM blocks of the planner."""
    idm_hidden: int = 256
    """Width of the inverse dynamics model's residual MLP."""
    idm_depth: int = 3
    """Residual FiLM blocks of the inverse dynamics model."""
    idm_all_episodes: bool = False
    """Train the IDM on every episode, not only successful ones (LDP uses suboptimal data for it)."""
    lr: float = 3e-4
    """AdamW learning rate (cosine decay)."""
    weight_decay: float = 1e-6
    """AdamW weight decay."""
    steps: int = 3000
    """Optimiser steps (each updates planner and IDM on their own batches)."""
    batch_size: int = 256
    """Windows (planner) and latent pairs (IDM) per batch."""
    seed: int = 0
    """Seed of initialisation, batches and diffusion noise."""
    device: str = "cpu"
    """Torch device for training and sampling."""

    def __post_init__(self) -> None:
        for name in ("horizon", "execute", "plan_samples", "diffusion_steps", "planner_hidden", "planner_depth",
                     "idm_hidden", "idm_depth", "steps", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"LDPConfig.{name}={getattr(self, name)} must be >= 1")
        if self.latent_clip <= 0:
            raise ValueError(f"LDPConfig.latent_clip={self.latent_clip} must be > 0")
        if self.condition not in CONDITIONS:
            raise ValueError(f"LDPConfig.condition={self.condition!r}; use 'plan' or 'patches'")
        if self.proprio_readout not in READOUTS:
            raise ValueError(f"LDPConfig.proprio_readout={self.proprio_readout!r}; use one of {', '.join(READOUTS)}")
        if self.plan_select not in SELECTIONS:
            raise ValueError(f"LDPConfig.plan_select={self.plan_select!r}; use one of {', '.join(SELECTIONS)}")
        if self.execute > self.horizon:
            raise ValueError(f"LDPConfig.execute={self.execute} exceeds horizon={self.horizon}; lower --execute")


def medoid_index(plans: Tensor) -> int:
    """Index of the medoid of sampled plans ``(K, ...)``: the one with the least summed L2 distance to the others.

    DDPM samples spread around the demos' distribution; the medoid is the sample most of the others agree
    with, a mode-seeking choice that stays one of the samples (a mean of two modes would be neither).
    """
    flat = plans.flatten(1)
    return int(torch.cdist(flat, flat).sum(dim=1).argmin())


def _latent_dims(wm: Any, latent: str) -> np.ndarray:
    if latent == "pooled":
        return np.arange(int(wm.latent_dim), dtype=np.int64)
    if latent == "task":
        dims = np.asarray(wm.task_dims, dtype=np.int64)
        if dims.size == 0:
            raise ValueError("latent='task' needs a tcwm checkpoint with task_dims (an alignment head); "
                             "use latent='pooled'")
        return dims
    raise ValueError(f"latent={latent!r}; use 'pooled' or 'task'")


class LDPAgent:
    """A trained latent planner + inverse dynamics model, acting on a world model's latents.

    Args:
        wm: the :class:`~tcwm_gym.world_model.TCWMWorldModel` whose latents were planned in.
        planner: the latent planner (eval mode is set here).
        idm: the inverse dynamics model.
        config: the LDP settings the models were trained with.
        latent_norm: standardisation of the planning latents.
        dims: indices of the pooled latent used for planning.
        seed: seed of the sampling noise.
        cond_norm: standardisation of the flattened patch latents (``condition="patches"``).
        readout: the proprio readout appended to the pooled latent, or the latent map (``proprio_readout``).
    """

    def __init__(self, wm: Any, planner: LatentPlanner, idm: InverseDynamics, config: LDPConfig,
                 latent_norm: Normalizer, dims: np.ndarray, seed: int = 0, cond_norm: Normalizer | None = None,
                 readout: np.ndarray | None = None) -> None:
        if config.condition == "patches" and cond_norm is None:
            raise ValueError("condition='patches' needs the patch standardisation (cond_norm)")
        if config.proprio_readout != "none" and readout is None:
            raise ValueError(f"proprio_readout={config.proprio_readout!r} needs the fitted readout")
        self.readout = None if readout is None else np.asarray(readout, np.float32)
        self.wm, self.config, self.cond_norm = wm, config, cond_norm
        self.device = torch.device(config.device)
        self.planner, self.idm = planner.to(self.device).eval(), idm.to(self.device).eval()
        self.latent_norm, self.dims = latent_norm, np.asarray(dims, dtype=np.int64)
        self.schedule = DDPMSchedule(config.diffusion_steps, config.schedule, device=self.device)
        self.generator = torch.Generator(device=self.device)
        self.plan_times: list[float] = []
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the sampling noise (and the timings) for a new episode."""
        if seed is not None:
            self.generator.manual_seed(int(seed))
        self.plan_times = []

    # -- latents ------------------------------------------------------------------
    def features(self, z: Any) -> Tensor:
        """Normalised planning latents: per-patch ``(..., N, d)`` -> ``(..., d')``."""
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        f = z.mean(dim=-2)[..., torch.as_tensor(self.dims, device=self.device)]
        if self.config.proprio_readout == "append":
            return self.latent_norm(with_readout(f, self.readout))
        return with_metric(self.latent_norm(f), self.readout if self.config.proprio_readout == "metric" else None)

    def condition(self, z: Any) -> Tensor:
        """The planner's conditioning of per-patch latents ``(..., N, d)``: :meth:`features`, or
        every patch flattened and standardised (``condition="patches"``)."""
        if self.config.condition == "plan":
            return self.features(z)
        z = torch.as_tensor(z, dtype=torch.float32, device=self.device)
        return self.cond_norm(z.flatten(-2))

    # -- sampling -----------------------------------------------------------------
    @torch.no_grad()
    def sample_plans(self, z_now: Any, z_goal: Any = None) -> Tensor:
        """``plan_samples`` sampled future planning latents ``(K, H_p, d')`` (normalised), denoised from ``N(0, I)``."""
        c_now = self.condition(as_single(z_now))[None]
        c_goal = None
        if self.config.goal_conditioned:
            if z_goal is None:
                raise ValueError("this LDP agent is goal-conditioned: pass z_goal")
            c_goal = self.condition(as_single(z_goal))[None]
        k = self.config.plan_samples
        c_now = c_now.expand(k, -1)
        c_goal = None if c_goal is None else c_goal.expand(k, -1)
        shape = (k, self.config.horizon, len(self.latent_norm.mean))
        return self.schedule.sample(lambda x, t: self.planner(x, t, c_now, c_goal), shape, generator=self.generator,
                                    clip=self.config.latent_clip, device=self.device)

    def plan_latents(self, z_now: Any, z_goal: Any = None) -> Tensor:
        """One plan ``(H_p, d')``: the only sample, or the medoid of ``plan_samples``."""
        plans = self.sample_plans(z_now, z_goal)
        return plans[medoid_index(plans)]

    @torch.no_grad()
    def decode_actions(self, z_now: Tensor, plan: Tensor) -> Tensor:
        """IDM actions ``(..., H_p, fs * A)`` for the pairs ``(z_now, plan[0]), (plan[0], plan[1]), ...``.

        ``plan`` is one plan ``(H_p, d')`` or a batch ``(K, H_p, d')`` decoded in one chain.
        """
        lead = plan.shape[:-2]
        start = z_now.expand(*lead, 1, z_now.shape[-1])
        zk = torch.cat([start, plan[..., :-1, :]], dim=-2).reshape(-1, plan.shape[-1])
        width = self.idm.action_width
        nxt = plan.reshape(-1, plan.shape[-1])
        acts = self.schedule.sample(lambda a, t: self.idm(a, t, zk, nxt), (nxt.shape[0], width),
                                    generator=self.generator, clip=1.0, device=self.device)
        return acts.reshape(*plan.shape[:-1], width)

    @torch.no_grad()
    def model_errors(self, z_now: Any, plans: Tensor, actions: Tensor) -> Tensor:
        """How far the world model predicts each plan's actions land from its latents: ``(K,)``.

        Args:
            z_now: the current per-patch latent ``(N, d)``.
            plans: the executed part of each plan ``(K, H, d')`` (normalised planning latents).
            actions: their decoded actions ``(K, H, fs * A)`` in ``[-1, 1]``.

        Returns:
            The mean squared gap between imagined and planned latents, per plan.
        """
        z = torch.as_tensor(as_single(z_now), dtype=torch.float32, device=self.wm.device)
        hist = z.expand(plans.shape[0], 1, *z.shape)
        imagined = self.wm.rollout(hist, actions.clamp(-1.0, 1.0).to(self.wm.device))
        return (self.features(imagined.to(self.device)) - plans).pow(2).mean(dim=(1, 2))

    def act(self, z_now: Any, z_goal: Any = None) -> np.ndarray:
        """Plan from ``z_now`` and return the ``H_a`` model steps to execute, ``(H_a, fs * A)`` in ``[-1, 1]``."""
        t0 = time.perf_counter()
        plans = self.sample_plans(z_now, z_goal)
        c_now = self.features(as_single(z_now))
        h_a = self.config.execute
        # Only the first H_a pairs are decoded: the rest of the plan is never executed.
        if self.config.plan_select == "model" and plans.shape[0] > 1:
            # Every sample's executed part is decoded and imagined; the one the model says its actions
            # realise runs.
            candidates = self.decode_actions(c_now, plans[:, :h_a])
            acts = candidates[int(self.model_errors(z_now, plans[:, :h_a], candidates).argmin())]
        else:
            acts = self.decode_actions(c_now, plans[medoid_index(plans)][:h_a])
        self.plan_times.append(time.perf_counter() - t0)
        return acts.clamp(-1.0, 1.0).cpu().numpy().astype(np.float32)

    def env_actions(self, z_now: Any, z_goal: Any = None) -> np.ndarray:
        """:meth:`act` split into env steps: ``(H_a * frameskip, action_dim)``."""
        return split_frameskip(self.act(z_now, z_goal), self.wm.frameskip)

    # -- files --------------------------------------------------------------------
    def save(self, out: str | Path) -> Path:
        """Write ``ldp.pt`` (weights, latent statistics) and ``ldp.json`` (config) atomically into ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        state = {"planner": self.planner.state_dict(), "idm": self.idm.state_dict(),
                 "latent_mean": torch.from_numpy(self.latent_norm.mean),
                 "latent_std": torch.from_numpy(self.latent_norm.std)}
        if self.cond_norm is not None:
            state.update(cond_mean=torch.from_numpy(self.cond_norm.mean), cond_std=torch.from_numpy(self.cond_norm.std))
        if self.readout is not None:
            state["readout"] = torch.from_numpy(self.readout)
        meta = {"config": dataclasses.asdict(self.config), "dims": self.dims.tolist(),
                "action_width": self.idm.action_width, "task": self.wm.task, "method": self.wm.method,
                "frameskip": self.wm.frameskip, "latent_dim": int(self.wm.latent_dim)}
        with atomic_path(out / WEIGHTS) as tmp:
            torch.save(state, tmp)
        write_text_atomic(out / CONFIG, json.dumps(meta, indent=2))
        return out

    @classmethod
    def load(cls, path: str | Path, wm: Any, seed: int = 0, device: str | None = None,
             execute: int | None = None, plan_samples: int | None = None,
             plan_select: str | None = None) -> "LDPAgent":
        """Load an agent saved by :func:`train_ldp` / :meth:`save` (a directory) for world model ``wm``.

        ``execute`` overrides the trained H_a: the weights do not depend on it (training sees whole
        windows), so how much of each plan runs before replanning is an evaluation choice; so is
        ``plan_samples``, the plans sampled per replanning, and ``plan_select``, how one of them is chosen.

        Raises:
            CheckpointError: missing files, or an LDP trained on another world model's latents.
        """
        path = Path(path)
        if not (path / CONFIG).is_file() or not (path / WEIGHTS).is_file():
            raise CheckpointError(f"{path} holds no {CONFIG} + {WEIGHTS}; train one with train_ldp / `tcwm ldp`")
        meta = json.loads((path / CONFIG).read_text())
        cfg_dict = dict(meta["config"], **({"device": device} if device else {}),
                        **({"execute": int(execute)} if execute is not None else {}),
                        **({"plan_samples": int(plan_samples)} if plan_samples is not None else {}),
                        **({"plan_select": plan_select} if plan_select is not None else {}))
        cfg = LDPConfig(**cfg_dict)
        width = int(wm.frameskip) * int(wm.action_dim)
        if (meta["action_width"], meta["frameskip"], meta["latent_dim"]) != (width, wm.frameskip, int(wm.latent_dim)):
            raise CheckpointError(
                f"{path} was trained for actions {meta['action_width']} / frameskip {meta['frameskip']} / "
                f"latent {meta['latent_dim']}, not {width} / {wm.frameskip} / {wm.latent_dim}; "
                "retrain it on this world model"
            )
        state = torch.load(path / WEIGHTS, map_location="cpu", weights_only=True)
        dims = np.asarray(meta["dims"], dtype=np.int64)
        cond_norm = None
        if cfg.condition == "patches":
            if "cond_mean" not in state:
                raise CheckpointError(f"{path}/{WEIGHTS} lacks the patch statistics its condition='patches' needs; "
                                      "retrain it")
            cond_norm = Normalizer(state["cond_mean"].numpy(), state["cond_std"].numpy())
        readout = None
        if cfg.proprio_readout != "none":
            if "readout" not in state:
                raise CheckpointError(f"{path}/{WEIGHTS} lacks the proprio readout its proprio_readout="
                                      f"{cfg.proprio_readout!r} needs; retrain it")
            readout = state["readout"].numpy()
        plan_dim = len(state["latent_mean"])  # the pooled dims, plus the readout's
        planner = LatentPlanner(plan_dim, cfg.horizon, cfg.goal_conditioned, cfg.planner_hidden, cfg.planner_depth,
                                cond_dim=None if cond_norm is None else len(cond_norm.mean))
        idm = InverseDynamics(plan_dim, width, cfg.idm_hidden, cfg.idm_depth)
        planner.load_state_dict(state["planner"])
        idm.load_state_dict(state["idm"])
        norm = Normalizer(state["latent_mean"].numpy(), state["latent_std"].numpy())
        return cls(wm, planner, idm, cfg, norm, dims, seed=seed, cond_norm=cond_norm, readout=readout)


def train_ldp(wm: Any, dataset: Any, cache: Any, config: LDPConfig = LDPConfig(), out: str | Path | None = None,
              progress: bool = True, checkpoint_every: int = 500) -> dict[str, Any]:
    """Train the latent planner and the IDM on a dataset's successful episodes, and save them.

    Args:
        wm: the world model whose latents are planned in.
        dataset: a dataset path (or an open :class:`~tcwm_gym.data.OfflineDataset`).
        cache: its token cache (path, open :class:`~tcwm_gym.data.embed.EmbeddingCache`, or
            ``None`` for the default path of the world model's encoder).
        config: LDP settings.
        out: directory for ``ldp.pt`` / ``ldp.json`` / ``metrics.json`` (``None``: do not save).
        progress: show a progress bar.
        checkpoint_every: with ``out``, write the training state (``train_state.pt``) every this many steps; a
            killed run called again with the same settings and data resumes from it, with the same result.

    Returns:
        Metrics: first / final losses of both models, sample counts, time and whether the
        success filter was applied.
    """
    from tqdm.auto import tqdm

    dims = _latent_dims(wm, config.latent)
    dev = torch.device(config.device)
    data: LDPData = build_ldp_data(wm, dataset, cache, dims, config.horizon, config.idm_all_episodes,
                                   condition=config.condition, proprio_readout=config.proprio_readout)
    torch.manual_seed(config.seed)
    gen = np.random.default_rng(config.seed)
    d = data.latents.shape[1]  # the pooled dims, plus the proprio readout's
    z = torch.from_numpy(data.latents).to(dev)
    c = z if data.cond is None else torch.from_numpy(data.cond).to(dev)  # conditioning rows
    planner = LatentPlanner(d, config.horizon, config.goal_conditioned, config.planner_hidden,
                            config.planner_depth, cond_dim=c.shape[1]).to(dev)
    idm = InverseDynamics(d, data.actions.shape[1], config.idm_hidden, config.idm_depth).to(dev)
    sched = DDPMSchedule(config.diffusion_steps, config.schedule, device=dev)
    params = list(planner.parameters()) + list(idm.parameters())
    opt = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    lr_at = lambda s: 0.5 * (1 + np.cos(np.pi * s / config.steps))  # noqa: E731
    sch = torch.optim.lr_scheduler.LambdaLR(opt, lr_at)
    acts = torch.from_numpy(data.actions).to(dev)
    hist: dict[str, list[float]] = {"planner": [], "idm": []}
    modules = {"planner": planner, "idm": idm}
    state_path = None if out is None else Path(out) / STATE
    key = {"config": dataclasses.asdict(config), "data": data.summary, "latent_dim": d}
    start, elapsed = 0, 0.0
    if state_path is not None and (resumed := load_train_state(state_path, modules, opt, sch, gen, key)):
        start, hist, elapsed = resumed["step"], resumed["hist"], resumed["elapsed_s"]
        log.info("resuming LDP training from %s at step %d of %d", state_path, start, config.steps)
    t0 = time.perf_counter()
    bs = config.batch_size
    for step in tqdm(range(start, config.steps), desc="ldp", disable=not progress, initial=start,
                     total=config.steps):
        w = gen.integers(0, len(data.now_idx), bs)
        x0 = z[data.plan_idx[w]]  # (B, H_p, d)
        goal = None
        if config.goal_conditioned:
            gi = data.end_idx[w] if config.goal == "final" else gen.integers(data.lo_idx[w], data.end_idx[w] + 1)
            goal = c[gi]
        noise = torch.randn_like(x0)
        t = sched.sample_timesteps(bs, device=dev)
        loss_p = torch.nn.functional.mse_loss(planner(sched.q_sample(x0, t, noise), t, c[data.now_idx[w]], goal), noise)
        p = gen.integers(0, len(data.pair_idx), bs)
        a0 = acts[p]
        noise_a = torch.randn_like(a0)
        ta = sched.sample_timesteps(bs, device=dev)
        zk, zn = z[data.pair_idx[p, 0]], z[data.pair_idx[p, 1]]
        loss_i = torch.nn.functional.mse_loss(idm(sched.q_sample(a0, ta, noise_a), ta, zk, zn), noise_a)
        opt.zero_grad(set_to_none=True)
        (loss_p + loss_i).backward()  # disjoint parameters: the same as two separate updates
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        sch.step()
        hist["planner"].append(float(loss_p.detach()))
        hist["idm"].append(float(loss_i.detach()))
        if state_path is not None and (step + 1) % max(1, checkpoint_every) == 0 and step + 1 < config.steps:
            state_path.parent.mkdir(parents=True, exist_ok=True)
            save_train_state(state_path, modules, opt, sch, step + 1, hist, gen, key,
                             elapsed + time.perf_counter() - t0)
    tail = max(1, min(50, config.steps // 5))
    metrics = {
        "planner_loss_first": float(np.mean(hist["planner"][:tail])),
        "planner_loss": float(np.mean(hist["planner"][-tail:])),
        "idm_loss_first": float(np.mean(hist["idm"][:tail])), "idm_loss": float(np.mean(hist["idm"][-tail:])),
        "steps": config.steps, "time_s": elapsed + time.perf_counter() - t0, "latent_dim": d,
        **({"resumed_at_step": start} if start else {}), **data.summary,
    }
    log.info("LDP trained: planner loss %.4f -> %.4f, IDM loss %.4f -> %.4f in %.0fs",
             metrics["planner_loss_first"], metrics["planner_loss"], metrics["idm_loss_first"],
             metrics["idm_loss"], metrics["time_s"])
    if out is not None:
        agent = LDPAgent(wm, planner, idm, config, data.latent_norm, dims, seed=config.seed, cond_norm=data.cond_norm,
                         readout=data.readout)
        agent.save(out)
        write_text_atomic(Path(out) / "metrics.json", json.dumps(metrics, indent=2))
        write_loss_curve(hist, Path(out))
        state_path.unlink(missing_ok=True)  # the run is complete: nothing to resume
        metrics["out"] = str(out)
    return metrics
