"""The goal-reaching evaluation behind ``tcwm plan``: two named protocols, six planners.

``--protocol`` (:mod:`agents.protocols`) fixes where starts and goals come from, the CEM
and MPC settings, the step budget, when success is tested and whether CEM may check its
plan in the simulator: ``dinowm`` is DINO-WM's evaluation (with its simulator feedback,
labelled in every output), ``strict`` has no simulator feedback and harder goals.
``--planner`` is ``cem`` (CEM-MPC through the world model), ``waypoint`` (the same CEM toward
waypoints among the training data's latents, :mod:`agents.waypoints`), ``oracle`` (the same CEM
with the simulator as the model, :mod:`agents.oracle`), ``ldp`` (latent diffusion planning),
``nn`` (the LDP's inverse dynamics tracking the nearest training frame's future,
:mod:`agents.retrieval`) or ``random`` (uniform random actions, the chance baseline).

``--perturb noise|jitter`` corrupts every observed frame before the model encodes it (the
paper's test-time perturbations: Gaussian pixel noise sigma 0.1, or colour jitter); goals stay
clean and success is still the simulator's test, so the drop in success is what the corrupted
observations cost the planner.

Episode ``k`` uses seed ``seed + k`` for its start and goal. The planners' own noise (CEM
samples, random actions) comes from a separate stream mixed from that episode seed and
``agent_seed`` (default: the checkpoint's training seed), so runs on two model seeds never
share their noise, and never replay the env's goal-sampling stream.

Writes ``episodes.csv`` (one row per episode), ``summary.json`` (success rate with its 95 %
Wilson interval, mean final latent distance, time per plan, the resolved protocol settings
and, for ``dinowm``, any deviation from DINO-WM's) and ``episodes.png`` (start, a few
executed frames and the goal of the first episodes) to the output folder. A killed run resumes:
finished episodes are kept as they end (:mod:`agents.episode_log`) and the same command goes on
from the first unfinished one, giving the rows an uninterrupted run gives.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from agents.common import stream_seed, wilson_interval
from agents.episode_log import ANY, EpisodeLog
from agents.episode_stats import ReachStats
from agents.protocols import ProtocolSettings, SimulatorCheck, episode_options, resolve_protocol
from tcwm_gym.atomic import atomic_path, write_text_atomic

__all__ = ["PlanEvalConfig", "run_plan_eval"]

log = logging.getLogger(__name__)

FINGERPRINT_ADDED = {"checkpoint_header": ANY, "wp_cost": "subgoal", "wp_snap": 1.0}
"""Fingerprint keys that episode logs written before them lack (resumed, then upgraded), each with the
value a run needs to continue such a log: the options' defaults, the behaviour those logs ran with."""


@dataclass(frozen=True)
class PlanEvalConfig:
    """Options of ``tcwm plan``; options left unset take the protocol's value."""

    checkpoint: str
    """World-model checkpoint (.safetensors)."""
    planner: Literal["cem", "waypoint", "oracle", "ldp", "nn", "random"] = "cem"
    """Planner: CEM-MPC on the model, CEM toward waypoints among the dataset's latents, the same CEM on the
    simulator (oracle), latent diffusion, the LDP's IDM tracking the nearest training frame's future (nn),
    or random actions."""
    protocol: Literal["strict", "dinowm"] = "strict"
    """Evaluation protocol: strict (no simulator feedback, hard goals, step budget) or dinowm (DINO-WM's, exactly)."""
    episodes: int = 50
    """Evaluation episodes."""
    seed: int = 99
    """Seed of episode k is seed + k (start state and goal)."""
    goal_source: Literal["random", "dataset"] | None = None
    """dinowm goals: the task's start/goal sampler or held-out dataset segments;
    None: as DINO-WM (random on Wall/PointMaze, dataset elsewhere)."""
    goal_h: int = 5
    """dinowm: model steps from a dataset segment's start to its goal, and the planning horizon (DINO-WM goal_H)."""
    dataset: str | None = None
    """Dataset of --goal-source dataset; None: the checkpoint's training dataset, its held-out episodes."""
    sim_feedback: bool | None = None
    """dinowm: replay CEM's mean plan in the simulator after each iteration and stop on success;
    None: on (never in strict)."""
    max_steps: int | None = None
    """Env-step budget per episode; None: strict the task's episode length, dinowm max-replans whole plans."""
    ldp: str | None = None
    """Folder of a trained LDP planner (`--planner ldp` and `nn`)."""
    ldp_samples: int | None = None
    """ldp: plans sampled per replanning, their medoid executed; None: the planner's own (1)."""
    ldp_select: Literal["medoid", "model"] = "medoid"
    """ldp: which sampled plan runs: the medoid, or the one the world model predicts its decoded actions realise."""
    nn_data: str | None = None
    """nn: dataset whose successful episodes are retrieved; None: the checkpoint's training dataset."""
    nn_mode: Literal["frame", "demo", "actions", "probe"] = "frame"
    """nn: the nearest frame of any demo at every plan, or one demo followed forward, chosen by its first frame
    (demo), by the first actions (actions) or the recorded object position (probe) a ridge map predicts from
    the episode's first frame."""
    nn_label: Literal["object", "relative"] = "object"
    """nn probe: label the demos by the object's (and handle's) position, or by its offset from the gripper."""
    nn_replay: bool = False
    """nn: execute the retrieved demo's recorded actions instead of the IDM's decoding of its latents."""
    nn_open_loop: bool = False
    """nn: after the first plan, step along the retrieved demo as it went instead of looking up the nearest frame."""
    horizon: int | None = None
    """CEM planning horizon in model steps; None: strict 5, dinowm goal-h."""
    samples: int | None = None
    """CEM samples per iteration; None: 300."""
    topk: int | None = None
    """CEM elites; None: 30."""
    iterations: int | None = None
    """CEM iterations per plan; None: 10 (dinowm on Push-T: 30)."""
    execute: int | None = None
    """Model steps executed before replanning; None: strict 5, dinowm the whole plan, LDP its trained H_a."""
    alpha_proprio: float | None = None
    """Weight of the proprio term of the CEM cost; None: 0 (dinowm on Wall and Push-T: 1)."""
    proprio_dims: Literal["all", "positions"] = "all"
    """Proprio dims of the proprio-head term: all, or positions (the goal pose, its velocities left out)."""
    max_replans: int | None = None
    """Plans per episode at most; None: 50."""
    agent_seed: int | None = None
    """Seed of the planner's own noise (CEM samples, random actions), mixed with each episode seed;
    None: the checkpoint's training seed."""
    perturb: Literal["none", "noise", "jitter"] = "none"
    """Perturbation of every observed frame before encoding (goal frames stay clean)."""
    substeps: int | None = None
    """PointMaze: MuJoCo steps per env step (5 = DINO-WM's maze); None: as the model's data. Another value than
    the data's is for the oracle and random actions only."""
    contact: Literal["slide", "dinowm"] | None = None
    """Wall: how a step that meets a wall ends (slide, or dinowm: DINO-WM's stop-and-push-back rule); None: as
    the model's data. Another rule than the data's is for the oracle and random actions only."""
    start_velocity: Literal["rest", "dinowm"] = "rest"
    """PointMaze, task-sampled starts: at rest, or moving as DINO-WM's maze sampler starts them (uniform in
    +-5.226 per axis, its velocity bound)."""
    sampler: Literal["task", "dinowm"] = "task"
    """Wall, task-sampled starts and goals: the task's own (anywhere in opposite rooms), or DINO-WM's
    sample_random_init_goal_states (opposite rooms, 3.4 = 2 dot std clear of every wall and border)."""
    plan_history: bool = False
    """CEM: plan from the last num_hist observed frames and actions (slower) instead of the current frame only."""
    out: str | None = None
    """Output folder (default: <checkpoint dir>/plan-<protocol>-<planner>[-<perturb>])."""
    episode_log: str | None = None
    """File keeping finished episodes so a killed run resumes (default: <out>/episodes.partial.jsonl)."""
    strip_episodes: int = 3
    """Episodes drawn in episodes.png."""
    threads: int = 1
    """torch CPU threads."""
    wp_lookahead: int | None = None
    """waypoint: path hops from the current node to CEM's subgoal; None: 0.8 x the CEM horizon."""
    wp_stride: int = 1
    """waypoint: model steps between graph nodes along a training episode."""
    wp_max_nodes: int = 8000
    """waypoint: graph nodes at most."""
    wp_cost: Literal["subgoal", "graph"] = "subgoal"
    """waypoint: CEM aims at a subgoal `wp_lookahead` hops along the path, or minimises the graph's cost-to-go."""
    wp_snap: float = 1.0
    """waypoint, graph cost: weight of a state's squared latent distance to its matched node (median-hop units)."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"--episodes {self.episodes} must be >= 1")
        if self.goal_h < 1:
            raise ValueError(f"--goal-h {self.goal_h} must be >= 1")
        if self.substeps is not None and self.substeps < 1:
            raise ValueError(f"--substeps {self.substeps} must be >= 1")
        if self.planner in ("ldp", "nn") and not self.ldp:
            raise ValueError(f"--planner {self.planner} needs --ldp DIR (train one with `tcwm train-ldp`)")
        if self.ldp_samples is not None and (self.planner != "ldp" or self.ldp_samples < 1):
            raise ValueError(f"--ldp-samples {self.ldp_samples}: a count >= 1, for --planner ldp only "
                             "(the other planners sample no latent plans)")
        if self.ldp_select != "medoid" and (self.planner != "ldp" or (self.ldp_samples or 1) < 2):
            raise ValueError(f"--ldp-select {self.ldp_select} chooses among sampled plans: use it with --planner ldp "
                             "and --ldp-samples K >= 2")


def _make_agent(cfg: PlanEvalConfig, st: ProtocolSettings, wm: Any, env: Any, run_seed: int) -> Any:
    if cfg.planner == "random":
        from agents.common import RandomAgent

        return RandomAgent(env.action_space, wm.frameskip, execute=st.execute, seed=cfg.seed, run_seed=run_seed)
    if cfg.planner in ("cem", "oracle", "waypoint"):
        from agents.cem import CEMAgent, CEMConfig
        from agents.oracle import OracleAgent

        ccfg = CEMConfig(horizon=st.horizon, samples=st.samples, topk=st.topk, iterations=st.iterations,
                         execute=st.execute, min_std=st.min_std, max_replans=st.max_replans, seed=cfg.seed,
                         alpha_proprio=0.0 if cfg.planner == "oracle" else st.alpha_proprio,
                         proprio_dims=cfg.proprio_dims)
        if cfg.planner == "oracle":
            return OracleAgent(wm, ccfg, env)
        cem = CEMAgent(wm, ccfg, rollout=env.imagine)
        return cem if cfg.planner == "cem" else _waypoint_agent(cfg, wm, cem)
    from agents.ldp import LDPAgent

    ldp = LDPAgent.load(cfg.ldp, wm, execute=cfg.execute, plan_samples=cfg.ldp_samples, plan_select=cfg.ldp_select)
    return ldp if cfg.planner == "ldp" else _retrieval_agent(cfg, wm, ldp)


def _retrieval_agent(cfg: PlanEvalConfig, wm: Any, ldp: Any) -> Any:
    """The LDP's IDM tracking the nearest training frame's future (``--planner nn``)."""
    from agents.retrieval import RetrievalAgent, retrieval_index

    train = wm.header.get("train", {})
    data, cache = (cfg.nn_data, None) if cfg.nn_data else (train.get("dataset"), train.get("cache"))
    if not data:
        raise ValueError("--planner nn needs --nn-data PATH: this checkpoint's header names no training dataset")
    labels = None
    if cfg.nn_mode == "probe":  # the demos' recorded object positions, decoded once from the dataset's states
        from agents.retrieval import first_object_positions
        from tcwm_gym.tasks import make_task

        task = make_task(wm.task, image_size=int(wm.header.get("image_size", 128)))
        try:
            labels = first_object_positions(task, data, cfg.nn_label)
        finally:
            task.close()
    return RetrievalAgent(ldp, retrieval_index(wm, ldp, data, cache), mode=cfg.nn_mode, labels=labels,
                          replay=cfg.nn_replay, open_loop=cfg.nn_open_loop)


def _waypoint_agent(cfg: PlanEvalConfig, wm: Any, cem: Any) -> Any:
    """CEM toward waypoints on the latent graph of the checkpoint's training episodes."""
    from agents.waypoints import LatentGraph, WaypointAgent, WaypointConfig

    train = wm.header.get("train", {})
    if not train.get("dataset"):
        raise ValueError("--planner waypoint needs the checkpoint's training dataset; this header names none")
    # A hop is one model step of recorded motion (stride 1), so a subgoal a little short of the
    # horizon is one CEM can reach and settle on.
    lookahead = cfg.wp_lookahead or max(1, round(0.8 * cem.config.horizon))
    wcfg = WaypointConfig(stride=cfg.wp_stride, max_nodes=cfg.wp_max_nodes, lookahead=lookahead, cost=cfg.wp_cost,
                          snap=cfg.wp_snap)
    graph = LatentGraph.from_dataset(wm, train["dataset"], train.get("train_episodes") or None, wcfg,
                                     cache=train.get("cache"))
    return WaypointAgent(cem, graph)


def _feedback(cfg: PlanEvalConfig, st: ProtocolSettings) -> bool:
    """Whether this run's planner checks its plans in the simulator (only CEM and the oracle optimise)."""
    return st.sim_feedback and cfg.planner in ("cem", "waypoint", "oracle")


def _next_actions(env: Any, agent: Any, cfg: PlanEvalConfig, check: SimulatorCheck | None) -> np.ndarray:
    """The env actions of one plan of ``agent`` from the env's current state."""
    if cfg.planner == "oracle":
        return agent.env_actions(stop=check)
    if cfg.planner not in ("cem", "waypoint"):
        return agent.env_actions(env.current_latent(), env.goal_latent())
    if cfg.plan_history:
        z_hist, a_hist = env.history()
        z_now, a_now = z_hist[0], None if a_hist is None else a_hist[0]
    else:
        z_now, a_now = env.current_latent(), None
    return agent.env_actions(z_now, env.goal_latent(), goal_proprio=env.goal_proprio, a_hist=a_now, stop=check)


def _episode(env: Any, agent: Any, cfg: PlanEvalConfig, st: ProtocolSettings, seed: int, options: dict[str, Any],
             run_seed: int, keep_frames: bool) -> dict[str, Any]:
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(agent, "reset"):
        # The random agent mixes in its run seed itself; the CEM planners get the mixed seed.
        agent.reset(seed=seed if cfg.planner == "random" else stream_seed(seed, run_seed))
    check = SimulatorCheck(env, env.wm.frameskip) if _feedback(cfg, st) else None
    frames = [env.task.render()] if keep_frames else []
    goal_frame = env.goal_frame if keep_frames else None
    at_start = bool(info["is_success"])
    stats = ReachStats.for_task(env.task)
    # DINO-WM tests success only after executing a plan, so a start already at the goal still plans.
    success = at_start and not st.success_at_plan_end
    steps, plans, t_plan, ended = 0, 0, 0.0, False
    while not (success or ended) and plans < st.max_replans:
        t0 = time.perf_counter()
        actions = _next_actions(env, agent, cfg, check)
        t_plan += time.perf_counter() - t0
        plans += 1
        for a in actions:
            obs, _, term, trunc, info = env.step(a)
            steps += 1
            if stats is not None:
                stats.update(env.task)
            success = bool(info["is_success"]) and not st.success_at_plan_end
            ended = bool(term or trunc)
            if success or ended:
                break
        if st.success_at_plan_end:
            success = bool(info["is_success"])  # the state reached by the executed plan
        if keep_frames:
            frames.append(env.task.render())
    return {"seed": seed, "success": bool(success), "success_at_start": at_start, "env_steps": steps, "plans": plans,
            "sim_checks": 0 if check is None else check.calls,
            "final_latent_distance": float(info["latent_distance"]), "time_per_plan_s": t_plan / max(1, plans),
            **({} if stats is None else stats.result()), "frames": frames, "goal_frame": goal_frame}


def run_plan_eval(cfg: PlanEvalConfig, progress: bool = True) -> dict[str, Any]:
    """Run the protocol; returns the summary (also written to ``summary.json``)."""
    import torch

    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.tasks.registry import task_spec
    from tcwm_gym.world_model import load_world_model

    torch.set_num_threads(cfg.threads)
    wm = load_world_model(cfg.checkpoint)
    st = resolve_protocol(cfg, wm.task, wm.frameskip, task_spec(wm.task).max_steps)
    run_seed = int(cfg.agent_seed if cfg.agent_seed is not None else wm.header.get("train", {}).get("seed", 0))
    suffix = "" if cfg.perturb == "none" else f"-{cfg.perturb}"
    out = Path(cfg.out or Path(cfg.checkpoint).parent / f"plan-{st.protocol}-{cfg.planner}{suffix}")
    out.mkdir(parents=True, exist_ok=True)
    goal_options = episode_options(cfg, st, wm)
    task_kwargs = _task_options(cfg, wm)
    env = TCWMPlanningEnv(wm.task, wm, max_episode_steps=st.max_steps, perturb=cfg.perturb, **task_kwargs)
    agent = _make_agent(cfg, st, wm, env, run_seed)
    done = EpisodeLog(out, _fingerprint(cfg), added=FINGERPRINT_ADDED, path=cfg.episode_log)
    rows = done.load()[: cfg.episodes]
    if rows:
        log.info("resuming %s at episode %d of %d", out, len(rows), cfg.episodes)
    done.start(rows)
    strips = [ep for k in range(min(len(rows), cfg.strip_episodes)) if (ep := done.strip(k)) is not None]
    desc = f"plan {st.protocol} {cfg.planner} {wm.task}"
    for k in tqdm(range(len(rows), cfg.episodes), desc=desc, disable=not progress, initial=len(rows),
                  total=cfg.episodes):
        seed = cfg.seed + k
        ep = _episode(env, agent, cfg, st, seed, goal_options(seed), run_seed, keep_frames=k < cfg.strip_episodes)
        if k < cfg.strip_episodes:
            strips.append(ep)
            done.save_strip(k, ep)
        rows.append({"protocol": st.protocol, "planner": cfg.planner, "sim_feedback": _feedback(cfg, st),
                     "perturb": cfg.perturb,
                     **{key: v for key, v in ep.items() if key not in ("frames", "goal_frame")}})
        done.append(rows[-1])
    env.close()
    summary = _summary(rows, cfg, st, wm, run_seed)
    if cfg.planner == "waypoint":
        g = agent.graph
        summary["waypoint"] = {"lookahead": g.config.lookahead, "stride": g.config.stride, "nodes": len(g.episode),
                               "edges": g.num_edges, "radius": g.radius, "cost": g.config.cost,
                               "snap": g.config.snap,
                               "edge_rms_median": float(np.median(g.lengths.data))}
    with atomic_path(out / "episodes.csv") as tmp, tmp.open("w", newline="") as fh:
        # Rows resumed from an older log may lack newer columns: the union, in first-seen order.
        w = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        w.writeheader()
        w.writerows(rows)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    _strip_figure(strips, out / "episodes.png")
    done.clear()
    summary["out"] = str(out)
    return summary


# Simulator options a plan may set on the evaluation env: option -> (task, value of data recorded without it, what).
SIM_OPTIONS: dict[str, tuple[str, Any, str]] = {
    "substeps": ("pointmaze", 1, "PointMaze option (DINO-WM's maze steps MuJoCo 5 times)"),
    "contact": ("wall", "slide", "Wall option (DINO-WM's DotWall stops and pushes back at walls)"),
}


def _task_options(cfg: PlanEvalConfig, wm: Any) -> dict[str, Any]:
    """Task options of the evaluation env: the model's data's, with ``--substeps`` / ``--contact`` if given.

    Raises:
        ValueError: an option on a task without it, or unlike the data's for a planner that uses the model.
    """
    options = wm.task_options
    for key, (task, default, what) in SIM_OPTIONS.items():
        value = getattr(cfg, key)
        if value is None:
            continue
        flag = "--" + key.replace("_", "-")
        if wm.task != task:
            raise ValueError(f"{flag} is a {what}; {wm.task} has none")
        data = type(default)(options.get(key, default))
        if value != data and cfg.planner not in ("oracle", "random"):
            raise ValueError(f"{flag} {value} runs the simulator unlike the model's data ({data}); "
                             "use it with --planner oracle or random, or train a model on data collected with it")
        options = {**options, key: value}
    return options


def _fingerprint(cfg: PlanEvalConfig) -> dict[str, Any]:
    """The settings that make two runs one run: all but the episode count, where outputs go and CPU threads."""
    ckpt = Path(cfg.checkpoint)
    fields = {k: v for k, v in asdict(cfg).items() if k not in ("episodes", "out", "episode_log", "threads",
                                                                 "strip_episodes")}
    for key, default in (("ldp_samples", None), ("ldp_select", "medoid"), ("nn_data", None), ("nn_mode", "frame"),
                         ("nn_replay", False), ("nn_open_loop", False), ("nn_label", "object"), ("proprio_dims", "all"),
                         ("substeps", None), ("contact", None), ("start_velocity", "rest"), ("sampler", "task")):
        if fields[key] == default:  # absent unless set, so logs written before the field still resume
            del fields[key]
    # The header hash tells a rebuilt checkpoint at the same path (same size) from the one the log was run with.
    return {**fields, "checkpoint_bytes": ckpt.stat().st_size if ckpt.is_file() else None,
            "checkpoint_header": _header_digest(ckpt) if ckpt.is_file() else None}


def _header_digest(ckpt: Path) -> str:
    from tcwm_gym.world_model.checkpoint import header_digest, read_header

    return header_digest(read_header(ckpt), length=12)


def _summary(rows: list[dict[str, Any]], cfg: PlanEvalConfig, st: ProtocolSettings, wm: Any,
             run_seed: int) -> dict[str, Any]:
    """One summary row: success with its 95 % Wilson interval, and everything needed to read it."""
    n, wins = len(rows), sum(bool(r["success"]) for r in rows)
    low, high = wilson_interval(wins, n)
    return {"task": wm.task, "method": wm.method, "planner": cfg.planner, "protocol": st.protocol,
            "goal_source": st.goal_source, "sim_feedback": _feedback(cfg, st), "perturb": cfg.perturb,
            "episodes": n, "successes": wins, "success_rate": wins / n, "success_ci95": [low, high],
            "success_at_start": sum(bool(r["success_at_start"]) for r in rows),
            "final_latent_distance": float(np.mean([r["final_latent_distance"] for r in rows])),
            "time_per_plan_s": float(np.mean([r["time_per_plan_s"] for r in rows])),
            "env_steps_mean": float(np.mean([r["env_steps"] for r in rows])),
            "sim_checks_mean": float(np.mean([r["sim_checks"] for r in rows])), "agent_seed": run_seed,
            "settings": asdict(st), "deviations": list(st.deviations), "config": asdict(cfg)}


def _strip_figure(episodes: list[dict[str, Any]], path: Path, cols: int = 6) -> None:
    """Start frame, evenly spaced executed frames, and the goal, one row per episode."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not episodes:
        return
    rows = []
    for ep in episodes:
        frames = ep["frames"]
        idx = np.linspace(0, len(frames) - 1, num=min(cols, len(frames))).round().astype(int)
        rows.append([frames[i] for i in idx] + ([ep["goal_frame"]] if ep["goal_frame"] is not None else []))
    width = max(len(p) for p in rows)  # short episodes need fewer columns
    fig = Figure(figsize=(1.6 * width, 1.7 * len(episodes)))
    FigureCanvasAgg(fig)
    for r, (ep, panels) in enumerate(zip(episodes, rows)):
        for c, img in enumerate(panels):
            ax = fig.add_subplot(len(episodes), width, r * width + c + 1)
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == len(panels) - 1 and ep["goal_frame"] is not None:
                ax.set_title("goal", fontsize=8)
        fig.axes[-len(panels)].set_title(f"seed {ep['seed']}: {'success' if ep['success'] else 'fail'}", fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
