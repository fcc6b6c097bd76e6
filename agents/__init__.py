"""Planners on a trained world model: CEM-MPC (navigation) and latent diffusion planning (manipulation)."""

from agents.cem import CEMAgent, CEMConfig, CEMPlanner, latent_goal_cost
from agents.common import split_frameskip

__all__ = ["CEMConfig", "CEMPlanner", "CEMAgent", "latent_goal_cost", "split_frameskip"]
