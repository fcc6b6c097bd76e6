"""tcwm-gym: task-centric world models on frozen visual foundation embeddings."""

__version__ = "0.1.0"

from tcwm_gym.envs import registration as _registration  # noqa: E402,F401  (registers the env ids)
