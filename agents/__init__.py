"""Planners on a trained world model: CEM-MPC (navigation) and latent diffusion planning (manipulation).

Both agents take per-patch latents from ``wm.encode`` and return model-step action chunks
``(steps, frameskip * action_dim)`` in ``[-1, 1]`` from ``act``, or the same split into env
steps ``(steps * frameskip, action_dim)`` from ``env_actions``.
"""

from agents.cem import CEMAgent, CEMConfig, CEMPlanner, latent_goal_cost
from agents.common import split_frameskip
from agents.diffusion import DDPMSchedule, InverseDynamics, LatentPlanner
from agents.ldp import LDPAgent, LDPConfig, train_ldp

__all__ = ["CEMConfig", "CEMPlanner", "CEMAgent", "latent_goal_cost", "split_frameskip", "DDPMSchedule",
           "LatentPlanner", "InverseDynamics", "LDPConfig", "LDPAgent", "train_ldp"]
