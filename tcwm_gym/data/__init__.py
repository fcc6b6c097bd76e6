"""Offline datasets: HDF5 format, collection, reading and the token cache."""

from tcwm_gym.data.dataset import OfflineDataset, episode_split
from tcwm_gym.data.format import DatasetWriter, Episode

__all__ = ["OfflineDataset", "episode_split", "DatasetWriter", "Episode"]
