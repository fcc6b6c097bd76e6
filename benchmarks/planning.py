"""Goal-reaching success under both protocols: CEM and LDP on TC-WM vs DINO-WM, random actions, oracle.

Usage::

    python -m benchmarks.planning [--cem-tasks wall pointmaze pusht reacher] [--ldp-tasks lift]
        [--protocol dinowm strict] [--seeds 0 1] [--episodes 50] [--samples 300 --iterations 10]
    python -m benchmarks.planning --time-plans [--cem-tasks wall] [--repeats 5]

The world models are the ones ``benchmarks.world_model`` trained on the same dataset, encoder
and step budget (``<wm-runs>/<task>/<method>-s<seed>/best.safetensors``). For every task,
protocol (:mod:`agents.protocols`) and world-model seed it evaluates:

* ``cem`` (CEM tasks) or ``ldp`` / ``ldp-nogoal`` (LDP tasks; the LDP paper's planner is not
  goal-conditioned, so it runs with and without the goal image) on each world model; ``ldp[-nogoal]-k<K>``
  with ``--ldp-samples K``: the same planner sampling K plans per replanning and executing their medoid
  (``-k<K>-mc`` with ``--ldp-select model``: the plan the world model says its decoded actions realise);
* ``nn`` / ``nn-demo`` / ``nn-actions`` / ``nn-probe`` with ``--ldp-nn frame demo actions probe`` (LDP
  tasks): the no-goal LDP's inverse dynamics tracking the next latents of the nearest training frame,
  or of one training demo followed forward, chosen by its first frame, by the first actions or by the
  object position (learnt from the demos' recorded states) predicted from the episode's first frame
  (:mod:`agents.retrieval`), model and data only;
* ``nn-<mode>-replay`` with ``--nn-replay``: the same lookups executing the retrieved demo's recorded
  actions instead of the IDM's (a nearest-neighbour behaviour replay); ``...-open`` with ``--nn-open-loop``:
  the demo retrieved first is followed as it went, not looked up again at every plan;
* ``waypoint`` with ``--waypoint`` (CEM tasks): the same CEM aimed at waypoints among the
  training data's latents (:mod:`agents.waypoints`), model and dataset only;
* ``random``: uniform random actions under the same budget, with the model seed as its own
  noise stream (``agent_seed``), so two seeds are two runs;
* ``oracle``: the same CEM with the simulator as the model (CEM tasks; robosuite has no
  goal-state distance), which tells a model failure from a planner failure.

``--perturb noise|jitter`` adds the robustness rows: the model planners on corrupted observed
frames (the baselines do not look at frames, so they are not re-run).

Every run uses episode seeds ``99 + k``. A CEM option left unset takes the protocol's value
(DINO-WM's 300 x 10 on ``dinowm``, whose horizon and executed steps are ``--goal-h``;
``--horizon`` / ``--execute`` are strict's). LDP is trained in the world model's latents on its
own training dataset (checkpoint header), or on ``--ldp-data TASK=PATH`` (e.g. more demos). A
row records the settings actually used, the world-model steps done (checkpoint header) and the
load average before and after the run. Rows are kept
under ``results/planning_runs/`` keyed by task, protocol, planner, method, seed and a hash of the
requested settings, and are reused only while the checkpoint is unchanged; beside each row,
``<key>.episodes.csv`` holds its episodes, and a row still running keeps its finished episodes in
``<key>.partial.jsonl`` there (committed), so it resumes from any checkout of the repository.
``--wm-runs shipped`` plans through the package's own checkpoints. Tables:
:mod:`benchmarks.planning_tables`; LDP's planners: :mod:`benchmarks.planning_ldp`; ``--time-plans``:
:mod:`benchmarks.planning_timing`.
"""

from __future__ import annotations

import argparse
import csv
import logging
import re
import shutil
from pathlib import Path
from typing import Any

from benchmarks import common
from benchmarks.common import QuietGuard, add_quiet_args, keep_row, kept_row, kept_rows, stamp
from benchmarks.planning_ldp import data_tag, keep_loss_curve, ldp_data, ldp_settings, ldp_used, train_ldp_for
from benchmarks.planning_models import checkpoint, recipe_of
from tcwm_gym.world_model.checkpoint import header_digest

SCHEMA = 2
"""Version of the kept rows: 1 was raw-unit CEM sampling with one random seed for all model seeds."""
PROTOCOLS = ["dinowm", "strict"]
MODELS = ["tcwm", "dinowm"]
"""World models compared; the baselines run in the TC-WM checkpoint's env (its latents are only reported)."""
BASELINES = {"random": "none", "oracle": "simulator"}
"""Baseline planner -> the ``method`` column of its rows (neither plans through a world model)."""
EPISODE_SEED = 99


def settings_id(settings: dict[str, Any]) -> str:
    """Short stable hash of a settings dict (part of each kept row's key)."""
    return header_digest(settings)


def row_key(task: str, protocol: str, planner: str, method: str, seed: int, settings_id: str) -> str:
    """Name of a kept row and of its episode files (``planner`` with a waypoint row's lookahead)."""
    return f"{task}-{protocol}-{planner}-{method}-s{seed}-{settings_id}"


def episode_rows(key: str, partial: bool = False) -> Path:
    """Per-episode rows of the row ``key``, committed beside it in ``results/planning_runs/``.

    ``partial``: the finished episodes of a row still running (``<key>.partial.jsonl``). It lives here rather
    than in the run folder so a row that outlasts a working session resumes from a clean checkout; the final
    ``<key>.episodes.csv`` lets every success count be checked episode by episode.
    """
    # common.RESULTS is read at call time: tests redirect the results folder
    return common.RESULTS / "planning_runs" / f"{key}.{'partial.jsonl' if partial else 'episodes.csv'}"


def kept_episodes(row: dict[str, Any]) -> list[dict[str, str]] | None:
    """The episode table of one kept row as read from its ``episodes.csv`` (``None`` where the row has none).

    Raises:
        ValueError: the table's successes disagree with the row's count (re-run the row).
    """
    key = row_key(row["task"], row["protocol"], row["planner"], row["method"], row["wm_seed"], row["settings_id"])
    path = episode_rows(key)
    if not path.exists():
        return None
    with path.open(newline="") as fh:
        eps = list(csv.DictReader(fh))
    if (n := sum(str(e["success"]) == "True" for e in eps)) != int(row["successes"]):
        raise ValueError(f"{path} holds {n} successes but its row {key} says {row['successes']}; "
                         "re-run the row with `python -m benchmarks.planning ... --rerun`")
    return eps


def model_identity(ckpt: Path) -> dict[str, Any]:
    """Optimiser steps done and requested (checkpoint header ``train``) and a hash of the whole header."""
    from tcwm_gym.world_model.checkpoint import header_digest, read_header

    head = read_header(ckpt)
    train = head.get("train", {})
    return {"wm_steps": int(train.get("step", -1)), "wm_budget": int(train.get("steps", -1)),
            "wm_id": header_digest(head)}


OWN_ROWS = {"substeps": None, "contact": None, "start_velocity": "rest", "sampler": "task"}
"""Plan options whose non-default values make rows of their own (absent at the default: older rows keep
their ids)."""


def goal_dataset(args: argparse.Namespace, task: str | None) -> Path | None:
    """The dataset ``--goal-dataset TASK=PATH`` names for ``task`` (``None``: each checkpoint's own held-out split)."""
    named = common.named_paths(getattr(args, "goal_dataset", None) or [], "--goal-dataset", "TASK=PATH",
                               "pusht=runs/pusht_goals_s2.h5")
    return named.get(task)


def requested(args: argparse.Namespace, protocol: str, ldp_task: bool, task: str | None = None) -> dict[str, Any]:
    """What the rows of one (task, protocol) ask for (``None`` = the protocol's value).

    All planners of a task share it, so its hash groups a model's rows with the random and
    oracle rows run beside them; the goal-image choice of LDP is in the planner's name.
    """
    base = {"schema": SCHEMA, "protocol": protocol, "episodes": args.episodes, "seed": args.episode_seed,
            "max_replans": args.max_replans, "max_steps": args.max_steps}
    if args.perturb != "none":  # absent when clean, so clean rows keep their keys
        base["perturb"] = args.perturb
    for key, default in OWN_ROWS.items():  # likewise: DINO-WM's maze steps, wall contact, starts, sampler
        if getattr(args, key, default) != default:
            base[key] = getattr(args, key)
    if (recipe := recipe_of(args.wm_runs)) is not None:  # another recipe's models: rows of their own
        base["recipe"] = recipe
    if (goals := goal_dataset(args, task)) is not None:  # dinowm goals from a dataset no model trained on
        base["goal_dataset"] = data_tag(goals)
    if ldp_task:
        return {**base, "ldp": {k: v for k, v in ldp_settings(args, True, task).items() if k != "goal_conditioned"}}
    # dinowm plans over its goal distance (horizon = execute = goal_h); --horizon is strict's.
    reach = {"goal_h": args.goal_h} if protocol == "dinowm" else {"horizon": args.horizon, "execute": args.execute}
    if args.alpha_proprio is not None:  # absent unless set, so the protocol's default keeps its rows
        reach["alpha_proprio"] = args.alpha_proprio
    if args.proprio_dims != "all":  # likewise
        reach["proprio_dims"] = args.proprio_dims
    return {**base, "samples": args.samples, "topk": args.topk, "iterations": args.iterations, **reach}


def used_settings(planner: str, summary: dict[str, Any], ldp: dict[str, Any] | None) -> dict[str, Any]:
    """Settings of a row as run: the resolved protocol's for CEM / oracle / random, the LDP's own for LDP.

    ``horizon`` and ``execute`` are the planner's own (LDP's H_p / H_a, not CEM's defaults).
    """
    st = summary["settings"]
    if ldp is not None:
        own = {k: v for k, v in ldp.items() if k not in ("planner_loss", "idm_loss")}
        if summary["config"].get("execute") is not None:  # H_a as evaluated (the trained one is a default)
            own["execute"] = summary["config"]["execute"]
        if summary["config"].get("ldp_samples") is not None:  # plans sampled per replanning, as evaluated
            own["plan_samples"] = summary["config"]["ldp_samples"]
        if summary["config"].get("ldp_select", "medoid") != "medoid":  # the choice among them, where not the medoid
            own["plan_select"] = summary["config"]["ldp_select"]
    elif planner == "random":
        own = {"execute": st["execute"]}
    else:
        own = {k: st[k] for k in ("horizon", "samples", "topk", "iterations", "execute", "min_std", "alpha_proprio")}
        if summary["config"].get("proprio_dims", "all") != "all":
            own["proprio_dims"] = summary["config"]["proprio_dims"]
        if planner == "waypoint":
            wp = summary["waypoint"]
            own.update(wp_lookahead=wp["lookahead"], wp_stride=wp["stride"], wp_nodes=wp["nodes"])
            if wp.get("cost", "subgoal") != "subgoal":  # the cost-to-go has no lookahead
                own.update(wp_cost=wp["cost"], wp_snap=wp["snap"])
                del own["wp_lookahead"]
    own.update(max_replans=st["max_replans"], max_steps=st["max_steps"], goal_source=st["goal_source"])
    cfg = summary["config"]
    own.update({k: cfg[k] for k, default in OWN_ROWS.items() if cfg.get(k, default) != default})
    if cfg.get("seed", EPISODE_SEED) != EPISODE_SEED:  # fresh episodes: said where it differs, as the id does
        own["episode_seed"] = cfg["seed"]
    return own


def wp_name(args: argparse.Namespace) -> str:
    """A waypoint row's planner name: its lookahead (``waypoint-la8``) or its cost-to-go (``waypoint-ctg``)."""
    if args.wp_cost == "graph":
        return "waypoint-ctg" + ("" if args.wp_snap == 1.0 else f"-snap{args.wp_snap:g}")
    return f"waypoint-la{args.wp_lookahead}"


def run_row(task: str, protocol: str, planner: str, method: str, seed: int, args: argparse.Namespace) -> dict:
    """One benchmark row: ``planner`` (cem, waypoint, ldp, ldp-nogoal, nn, nn-demo, nn-actions, nn-probe, random,
    oracle) on ``task`` for model seed ``seed``."""
    from agents.plan_eval import PlanEvalConfig, run_plan_eval
    from agents.protocols import GOAL_H

    want = requested(args, protocol, task in args.ldp_tasks, task)
    sid = settings_id(want)
    # The baselines plan through no model; they borrow the TC-WM run's checkpoint for the env's latents.
    ckpt = checkpoint(args.wm_runs, task, "tcwm" if method in BASELINES.values() else method, seed)
    ident = model_identity(ckpt)
    name = wp_name(args) if planner == "waypoint" else planner  # lookahead and cost are not in `want`
    key = row_key(task, protocol, name, method, seed, sid)
    if not args.rerun and (row := kept_row("planning", key)) is not None and row.get("wm_id") == ident["wm_id"]:
        return row
    ldp_dir, data = None, ldp_data(args, task)
    retrieval = planner.startswith("nn")
    ldp_base, plan_samples = ldp_variant(planner) if planner.startswith("ldp") else (planner, None)
    if planner.startswith("ldp") or retrieval:  # nn retrieves with the no-goal LDP's IDM, from its data
        ldp_dir = train_ldp_for(ckpt, ldp_settings(args, ldp_base == "ldp", task), ident["wm_id"], data)
    # LDP runs H_a model steps per plan; random actions on an LDP task take the same H_a per "plan",
    # so both run the same budget.
    execute = want["ldp"]["execute"] if "ldp" in want else want.get("execute")
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="ldp" if planner.startswith("ldp") else
                         "nn" if retrieval else planner, protocol=protocol,
                         nn_data=str(data) if retrieval and data is not None else None, ldp_samples=plan_samples,
                         ldp_select=ldp_selection(planner) if planner.startswith("ldp") else "medoid",
                         **nn_options(planner),
                         episodes=args.episodes, seed=want["seed"], max_steps=args.max_steps,
                         max_replans=args.max_replans, samples=want.get("samples"), topk=want.get("topk"),
                         iterations=want.get("iterations"), horizon=want.get("horizon"), execute=execute,
                         goal_h=want.get("goal_h", GOAL_H), alpha_proprio=want.get("alpha_proprio"),
                         proprio_dims=want.get("proprio_dims", "all"),
                         agent_seed=seed, ldp=None if ldp_dir is None else str(ldp_dir),
                         wp_lookahead=args.wp_lookahead, wp_cost=args.wp_cost, wp_snap=args.wp_snap,
                         out=str(ckpt.parent / f"plan-{protocol}-{name}-{sid}"),
                         episode_log=str(episode_rows(key, partial=True)),
                         substeps=want.get("substeps"), contact=want.get("contact"),
                         start_velocity=want.get("start_velocity", "rest"), sampler=want.get("sampler", "task"),
                         **({} if (goals := goal_dataset(args, task)) is None else
                            {"dataset": str(goals), "goal_source": "dataset"}),
                         **({"perturb": want["perturb"]} if "perturb" in want else {}))
    with QuietGuard.from_args(args).section(threads=1) as timing:  # time_per_plan_s is a timing
        s = run_plan_eval(cfg, progress=False)
    shutil.copyfile(Path(s["out"]) / "episodes.csv", episode_rows(key))
    ldp = None if ldp_dir is None else ldp_used(ldp_dir)
    used = used_settings(planner, s, ldp)
    if "goal_dataset" in want:  # `<file>:<episodes>` of --goal-dataset
        used["goal_dataset"] = want["goal_dataset"]
    if ldp is not None and "data" in want["ldp"]:  # `<file>:<episodes>` of --ldp-data, beside demos=
        used["data"] = want["ldp"]["data"]
    low, high = s["success_ci95"]
    # A cost-to-go row is its own planner in the tables (a lookahead row keeps `waypoint`, as before).
    row = {"task": task, "protocol": protocol, "planner": name if name.startswith("waypoint-ctg") else planner,
           "method": method, "wm_seed": seed,
           "agent_seed": s["agent_seed"], "settings_id": sid, "budget": budget_label(want),
           "perturb": s.get("perturb", "none"),  # as run_plan_eval applied it
           "episodes": s["episodes"], "successes": s["successes"], "success_rate": s["success_rate"],
           "ci95_low": low, "ci95_high": high, "success_at_start": s["success_at_start"],
           "final_latent_distance": s["final_latent_distance"], "time_per_plan_s": s["time_per_plan_s"],
           "env_steps_mean": s["env_steps_mean"], "sim_feedback": s["sim_feedback"],
           "sim_checks_mean": s["sim_checks_mean"], "deviations": "; ".join(s["deviations"]),
           "horizon": used.get("horizon", ""), "execute": used["execute"], "max_steps": used["max_steps"],
           **ident, "load1_start": timing["load1"], "schema": SCHEMA, **stamp(seed, **used),
           **timing}  # the guard's load columns (start and end of the timed run) win over stamp's
    if ldp is not None:
        row.update(ldp_planner_loss=ldp["planner_loss"], ldp_idm_loss=ldp["idm_loss"])
        keep_loss_curve(ldp_dir, key)
    keep_row("planning", key, row)
    return row


LDP_ROW = re.compile(r"(ldp(?:-nogoal)?)(?:-k(\d+)(-mc)?)?")
"""An LDP row name: the trained planner, ``-k<K>`` plans sampled per replanning, ``-mc`` model-checked choice."""


def ldp_variant(planner: str) -> tuple[str, int | None]:
    """An LDP row name ``ldp[-nogoal][-k<K>[-mc]]``: the trained planner it uses and the plans sampled per
    replanning (``-k<K>``: K, one of them executed; ``None``: one, the planner's own)."""
    m = LDP_ROW.fullmatch(planner)
    if m is None:
        raise ValueError(f"{planner!r} is not an LDP row name (ldp, ldp-nogoal, with -k<K> for K sampled plans "
                         "and -mc for the model-checked choice among them)")
    return m.group(1), None if m.group(2) is None else int(m.group(2))


def ldp_selection(planner: str) -> str:
    """How an LDP row chooses among its sampled plans: ``model`` (``-mc``) or ``medoid``."""
    ldp_variant(planner)  # the name is an LDP row's
    return "model" if planner.endswith("-mc") else "medoid"


def nn_options(planner: str) -> dict[str, Any]:
    """The retrieval settings a row name ``nn[-<mode>][-rel][-replay[-open]]`` says (PlanEvalConfig's ``nn_*``)."""
    base = planner.removesuffix("-open")
    opened = base != planner
    base, replay = base.removesuffix("-replay"), base.endswith("-replay")
    base, rel = base.removesuffix("-rel"), base.endswith("-rel")
    return {"nn_mode": base[3:] if base.startswith("nn-") else "frame", "nn_replay": replay,
            "nn_open_loop": opened, "nn_label": "relative" if rel else "object"}


def nn_mode(planner: str) -> str:
    """The retrieval lookup a row name says (``frame`` for ``nn[-replay[-open]]``)."""
    return nn_options(planner)["nn_mode"]


def budget_label(want: dict[str, Any]) -> str:
    """Readable form of the requested settings; ``p`` marks a value left to the protocol."""
    def v(x: Any) -> str:
        return "p" if x is None else str(x)

    tail = f"e{want['episodes']}-r{v(want['max_replans'])}-t{v(want['max_steps'])}" + (
        f"-{want['perturb']}" if "perturb" in want else "") + (f"-m{want['recipe']}" if "recipe" in want else "") + (
        f"-ss{want['substeps']}" if "substeps" in want else "") + (
        f"-ct{want['contact']}" if "contact" in want else "") + (
        f"-sv{want['start_velocity']}" if "start_velocity" in want else "") + (
        f"-sm{want['sampler']}" if "sampler" in want else "") + (
        f"-gd{Path(want['goal_dataset'].rsplit(':', 1)[0]).stem}" if "goal_dataset" in want else "") + (
        f"-es{want['seed']}" if want.get("seed", EPISODE_SEED) != EPISODE_SEED else "")
    if "ldp" in want:
        ldp = want["ldp"]
        cond = f"-c{ldp['condition']}" if "condition" in ldp else ""
        cond += {"append": "-pr", "metric": "-pm"}.get(ldp.get("proprio_readout", "none"), "")
        if "planner_hidden" in ldp:  # a resized planner: its own rows
            cond += f"-w{ldp['planner_hidden']}x{ldp['planner_depth']}"
        # The dataset's file stem (e.g. lift200, lift_mix200): two datasets of one size are two rows.
        cond += f"-{Path(ldp['data'].rsplit(':', 1)[0]).stem}" if "data" in ldp else ""
        return f"ldp-h{ldp['horizon']}-x{ldp['execute']}-d{ldp['diffusion_steps']}-n{ldp['steps']}{cond}-{tail}"
    reach = f"g{want['goal_h']}" if "goal_h" in want else f"h{v(want['horizon'])}-x{v(want['execute'])}"
    reach += f"-a{want['alpha_proprio']}" if "alpha_proprio" in want else ""
    reach += "-pos" if want.get("proprio_dims") == "positions" else ""
    return f"n{v(want['samples'])}-i{v(want['iterations'])}-{reach}-{tail}"


def _planners(args: argparse.Namespace, family: str) -> list[str]:
    """The planner names of one family (``cem`` or ``ldp``) this invocation runs, in run order."""
    if family == "cem":
        return ["cem"] + (["waypoint"] if args.waypoint else [])
    # One sampled plan ("") and the medoid of K sampled plans ("-kK") for each enabled goal variant.
    mc = "-mc" if args.ldp_select == "model" else ""
    sample_tags = ([""] if args.ldp_one_plan else []) + [f"-k{n}{mc}" for n in args.ldp_samples if n > 1]
    variants = [name for name, on in (("ldp", args.ldp_goal), ("ldp-nogoal", args.ldp_nogoal)) if on]
    names = [v + k for v in variants for k in sample_tags]
    for lookup in args.ldp_nn:
        name = "nn" + ("" if lookup == "frame" else f"-{lookup}")
        name += "-rel" if lookup == "probe" and args.nn_label == "relative" else ""
        name += "-replay" if args.nn_replay else ""
        name += "-open" if args.nn_open_loop else ""
        names.append(name)
    return names


def cells(args: argparse.Namespace) -> list[tuple[str, str, str, str, int]]:
    """``(task, protocol, planner, method, seed)`` of every row this invocation asks for, in run order."""
    out = []
    for family, tasks in (("cem", args.cem_tasks), ("ldp", args.ldp_tasks)):
        planners = _planners(args, family)
        for task in tasks:
            for protocol in args.protocol:
                for seed in args.seeds:
                    out += [(task, protocol, p, m, seed) for p in planners for m in args.methods]
                    # Neither baseline looks at the frames, so a perturbed run of one repeats its clean run.
                    out += [(task, protocol, b, BASELINES[b], seed) for b in args.baselines
                            if not (b == "oracle" and family == "ldp") and args.perturb == "none"]
    return out


def parser() -> argparse.ArgumentParser:
    """The benchmark's command line (every CEM option defaults to the protocol's value)."""
    from agents.ldp import LDPConfig
    from agents.ldp_data import CONDITIONS

    ldp = LDPConfig()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cem-tasks", nargs="*", default=["wall", "pointmaze", "pusht", "reacher"])
    p.add_argument("--ldp-tasks", nargs="*", default=[], help="robosuite tasks planned with LDP (lift can square)")
    p.add_argument("--protocol", nargs="+", choices=PROTOCOLS, default=PROTOCOLS)
    p.add_argument("--methods", nargs="*", default=MODELS,
                   help="world models planned through: run folders <wm-runs>/<task>/<method>-s<seed> "
                        "(tcwm, dinowm, or any other variant trained there, e.g. an ablation)")
    p.add_argument("--baselines", nargs="*", choices=list(BASELINES), default=list(BASELINES),
                   help="planner baselines run beside the models (default: all; the flag with no values: none)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="world-model seeds")
    p.add_argument("--episodes", type=int, default=50, help="episodes per row (seeds --episode-seed + k)")
    p.add_argument("--episode-seed", type=int, default=EPISODE_SEED,
                   help="seed of episode 0 (episode k: seed + k); another value gives rows of their own, on fresh "
                        "starts and noise streams (budget label -es<seed>)")
    for name in ("samples", "topk", "iterations", "max-replans", "max-steps"):
        p.add_argument(f"--{name}", type=int, default=None, help="default: the protocol's")
    p.add_argument("--horizon", type=int, default=None, help="strict's CEM horizon (default 5; --time-plans too)")
    p.add_argument("--execute", type=int, default=None, help="strict's model steps per plan (default 5)")
    p.add_argument("--goal-h", type=int, default=5, help="dinowm: goal distance and horizon in model steps")
    p.add_argument("--alpha-proprio", type=float, default=None,
                   help="CEM's weight of the proprio term (default: the protocol's; its own rows when set)")
    p.add_argument("--proprio-dims", default="all", choices=["all", "positions"],
                   help="proprio dims of that term: all, or positions (velocities left out; its own rows, budget -pos)")
    p.add_argument("--ldp-steps", type=int, default=ldp.steps, help="LDP training steps")
    p.add_argument("--ldp-horizon", type=int, default=ldp.horizon, help="LDP planned latents H_p")
    p.add_argument("--ldp-execute", type=int, default=ldp.execute, help="LDP executed steps H_a")
    p.add_argument("--ldp-diffusion-steps", type=int, default=ldp.diffusion_steps)
    p.add_argument("--ldp-condition", default=ldp.condition, choices=list(CONDITIONS),
                   help="LDP planner conditioning: the planned latent, or every patch of the current frame")
    p.add_argument("--ldp-proprio-readout", default="none", choices=["none", "append", "metric"],
                   help="train the LDP planner on the pooled latent with a ridge readout of the proprio appended "
                        "(budget `-pr`) or folded into its metric (`-pm`), so the gripper's state weighs in a plan "
                        "as much as the scene; rows of their own")
    p.add_argument("--ldp-planner-hidden", type=int, default=ldp.planner_hidden,
                   help="width of the LDP planner's residual MLP (another value: rows of their own, budget `-w<W>x<D>`)")
    p.add_argument("--ldp-planner-depth", type=int, default=ldp.planner_depth,
                   help="residual FiLM blocks of the LDP planner (another value: rows of their own)")
    p.add_argument("--goal-dataset", nargs="*", default=[], metavar="TASK=PATH",
                   help="dinowm goals: segments of every episode of this dataset of the task instead of each "
                        "checkpoint's held-out split (or Wall's / PointMaze's sampler), so models trained on different "
                        "data plan towards the same goals (collect it with a seed none of them was trained on); rows "
                        "of their own, budget `-gd<stem>`")
    p.add_argument("--ldp-data", nargs="*", default=[], metavar="TASK=PATH",
                   help="train LDP on this dataset of the task (e.g. more demos, `tcwm merge`) instead of the world "
                        "model's own; its token cache must exist (`tcwm embed`)")
    p.add_argument("--ldp-samples", nargs="*", type=int, default=[], metavar="K",
                   help="also LDP rows that sample K plans per replanning and execute their medoid "
                        "(rows `ldp[-nogoal]-k<K>`; the same trained planner)")
    p.add_argument("--ldp-select", default="medoid", choices=["medoid", "model"],
                   help="how the --ldp-samples K rows choose among their plans: the medoid, or the plan whose "
                        "decoded actions the world model predicts to realise it most closely (rows `...-k<K>-mc`)")
    p.add_argument("--no-ldp-one-plan", dest="ldp_one_plan", action="store_false",
                   help="skip the one-plan LDP rows, run only the --ldp-samples K rows (e.g. when a failing "
                        "episode is long and the one-plan row is known)")
    p.add_argument("--no-ldp-nogoal", dest="ldp_nogoal", action="store_false",
                   help="skip the LDP run without the goal image")
    p.add_argument("--no-ldp-goal", dest="ldp_goal", action="store_false",
                   help="skip the goal-conditioned LDP run")
    p.add_argument("--ldp-nn", nargs="+", default=[], choices=["frame", "demo", "actions", "probe"],
                   help="also the retrieval planner: the no-goal LDP's IDM tracking the future of the nearest "
                        "training frame (frame: rows `nn`) or of one demo followed forward, chosen by its first "
                        "frame (demo: `nn-demo`), by predicted first actions (actions: `nn-actions`) or by the "
                        "object position predicted from it, learnt from the demos' recorded states (probe: "
                        "`nn-probe`); "
                        "agents/retrieval.py")
    p.add_argument("--nn-replay", action="store_true",
                   help="the retrieval rows execute the retrieved demo's recorded actions, not the IDM's "
                        "(rows `nn-<mode>-replay`)")
    p.add_argument("--nn-label", choices=["object", "relative"], default="object",
                   help="the probe lookup's labels: the object's position, or its offset from the gripper "
                        "(rows `nn-probe-rel...`)")
    p.add_argument("--nn-open-loop", action="store_true",
                   help="the retrieval rows step along the demo retrieved first, as it went, instead of looking up "
                        "the nearest frame at every plan (rows `...-open`; with --nn-replay: its actions in order)")
    p.add_argument("--waypoint", action="store_true",
                   help="also CEM toward waypoints among the training data's latents (agents/waypoints.py)")
    p.add_argument("--wp-lookahead", type=int, default=8, help="waypoint: path hops to the subgoal")
    p.add_argument("--wp-cost", choices=["subgoal", "graph"], default="subgoal",
                   help="waypoint: CEM toward a subgoal on the path, or CEM on the graph's cost-to-go "
                        "(rows `waypoint-ctg`)")
    p.add_argument("--wp-snap", type=float, default=1.0,
                   help="waypoint, graph cost: weight of the squared latent distance to the matched nodes")
    p.add_argument("--substeps", type=int, default=None,
                   help="PointMaze: MuJoCo steps per env step (5 = DINO-WM's maze, 5x the reach per plan; default: "
                        "as the models' data); oracle and random rows only")
    p.add_argument("--contact", choices=["slide", "dinowm"], default=None,
                   help="Wall: how a step that meets a wall ends (dinowm: DINO-WM's stop-and-push-back rule; default: "
                        "as the models' data); oracle and random rows only")
    p.add_argument("--start-velocity", choices=["rest", "dinowm"], default="rest",
                   help="PointMaze starts from the task's sampler: at rest, or moving as DINO-WM's maze sampler "
                        "starts them (uniform in +-5.226 per axis); rows of their own")
    p.add_argument("--sampler", choices=["task", "dinowm"], default="task",
                   help="Wall starts and goals from the task's sampler: anywhere in opposite rooms, or as DINO-WM's "
                        "sampler draws them (3.4 = 2 dot std clear of every wall and border); rows of their own")
    p.add_argument("--perturb", choices=["none", "noise", "jitter"], default="none",
                   help="corrupt every observed frame (pixel noise sigma 0.1 / colour jitter) for the robustness rows")
    p.add_argument("--wm-runs", default="runs/bench-wm/runs",
                   help="world-model benchmark runs, or `shipped`: the package's checkpoints (TC-WM seed 0; seed k: "
                        "benchmarks/checkpoints/TASK-sK.safetensors, rebuilt by `tcwm build-default TASK --seed k`; "
                        "--methods dinowm: TASK-dinowm-sK.safetensors there, trained on the same data), "
                        "or `shipped:RECIPE`: a changed recipe's TASK-RECIPE-sK.safetensors there, as its own rows")
    p.add_argument("--rerun", action="store_true",
                   help="evaluate the requested rows again even where kept (e.g. for newer episode columns); "
                        "the new row replaces the kept one")
    p.add_argument("--time-plans", action="store_true",
                   help="only time one CEM plan per method, TC-WM and DINO-WM alternately in this process")
    p.add_argument("--repeats", type=int, default=5, help="--time-plans: timed plans per method")
    add_quiet_args(p)
    return p


def main(argv: list[str] | None = None) -> None:
    from benchmarks.planning_tables import order, write_tables

    p = parser()
    args = p.parse_args(argv)
    from agents.plan_eval import SIM_OPTIONS

    for key in SIM_OPTIONS:  # the simulator options plan_eval refuses for planners that use a model
        if (value := getattr(args, key)) is not None and (args.methods or args.ldp_tasks or args.time_plans):
            p.error(f"--{key} {value} runs the simulator unlike the models' data: only the oracle and "
                    "random rows are meaningful; pass --methods with no values and no --ldp-tasks")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.time_plans:
        from benchmarks.planning_timing import run_timing

        run_timing(args)
        return
    for task, protocol, planner, method, seed in cells(args):
        row = run_row(task, protocol, planner, method, seed, args)
        logging.info("%s", {k: row[k] for k in ("task", "protocol", "planner", "method", "wm_seed", "success_rate",
                                                "time_per_plan_s")})
        write_tables(kept_rows("planning", order=order))  # current after every run


if __name__ == "__main__":
    main()
