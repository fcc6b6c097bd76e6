"""Planners on a trained world model: CEM-MPC (navigation), its simulator oracle, and latent diffusion planning.

Both agents take per-patch latents from ``wm.encode`` and return model-step action chunks
``(steps, frameskip * action_dim)`` in ``[-1, 1]`` from ``act``, or the same split into env
steps ``(steps * frameskip, action_dim)`` from ``env_actions``.
"""

from agents.cem import ActionScale, CEMAgent, CEMConfig, CEMPlanner
from agents.common import split_frameskip
from agents.objectives import latent_goal_cost
from agents.oracle import OracleAgent
from agents.diffusion import DDPMSchedule, InverseDynamics, LatentPlanner
from agents.ldp import LDPAgent, LDPConfig, train_ldp

__all__ = ["CEMConfig", "ActionScale", "CEMPlanner", "CEMAgent", "OracleAgent", "latent_goal_cost", "split_frameskip",
           "DDPMSchedule", "LatentPlanner", "InverseDynamics", "LDPConfig", "LDPAgent", "train_ldp"]
