"""Helper (not a test module): build the tiny "wall" checkpoint the env tests share.

Imported by the test files of this folder, each of which builds it once per module with a
module-scoped fixture. (A conftest.py here would shadow tests/conftest.py's helpers, which
other folders import as ``from conftest import ...``.)
"""

from __future__ import annotations

from pathlib import Path

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)
"""Model options of the tiny checkpoint (as in tests/world_model/test_api.py)."""


def build_wall_checkpoint(root: Path) -> tuple[Path, Path]:
    """Train a 16-px random-encoder (dim 24, 2x2 grid) TC-WM on the dot dataset (task "wall").

    Returns:
        (checkpoint path, dataset path).
    """
    import torch

    from conftest import write_dot_dataset
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.world_model.train import TrainConfig, train

    torch.set_num_threads(1)
    ds = write_dot_dataset(root / "dots.h5", episodes=5, length=24, size=16)
    cache = embed_dataset(ds, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    cfg = TrainConfig(dataset=str(ds), cache=str(cache), out=str(root / "run"), epochs=1, steps_per_epoch=4,
                      batch_size=8, val_batches=1, vis_steps=0)
    train(cfg, SMALL, progress=False)
    return root / "run" / "best.safetensors", Path(ds)
