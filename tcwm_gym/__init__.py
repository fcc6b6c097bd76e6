"""tcwm-gym: task-centric world models on frozen visual foundation embeddings."""

__version__ = "0.1.0"
