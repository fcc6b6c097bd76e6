"""TC-WM world model on frozen patch tokens: config, predictor, heads, losses, model."""

from .config import PROFILES, ModelConfig, get_profile
from .losses import effective_rank, info_nce
from .model import WorldModel
from .predictor import ViTPredictor, frame_causal_mask
from .api import TCWMWorldModel, load_world_model

__all__ = [
    "ModelConfig", "PROFILES", "get_profile", "WorldModel", "ViTPredictor", "frame_causal_mask",
    "info_nce", "effective_rank", "TCWMWorldModel", "load_world_model",
]
