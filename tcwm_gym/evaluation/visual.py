"""Train the visualisation-only decoder from frozen embeddings to pixels.

The decoder learns ``tokens -> frame`` on the cached (frozen) tokens of the training
episodes. At use time it is fed the world model's *reconstructed* or *predicted*
embeddings (``decode_embedding(z)``), which is how rollouts are shown as pictures. It is
trained after, and apart from, the world model, so it cannot shape the latent space.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache
from tcwm_gym.world_model.api import VIS_PREFIX
from tcwm_gym.world_model.checkpoint import read_checkpoint, save_checkpoint
from tcwm_gym.world_model.heads import VisualDecoder

__all__ = ["visual_loss", "train_visual_decoder", "resize_frames"]

log = logging.getLogger(__name__)


def resize_frames(frames: np.ndarray, size: int) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` -> float ``(B, 3, size, size)`` in ``[0, 1]`` (area resampling)."""
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float() / 255.0
    if x.shape[-1] != size:
        x = F.interpolate(x, size=(size, size), mode="area")
    return x


def visual_loss(decoder: VisualDecoder, embeddings: torch.Tensor, targets: torch.Tensor,
                background: torch.Tensor | None = None, fg_weight: float = 0.0) -> torch.Tensor:
    """Pixel MSE of the decoder on *detached* embeddings: no gradient reaches their source.

    With a ``background`` (the mean training frame) each pixel is weighted by
    ``1 + fg_weight * |target - background|``: the agent (a dot of a few pixels, a thin arm)
    is otherwise too small a share of the MSE for the decoder to draw it at all.
    """
    err = (decoder(embeddings.detach()) - targets) ** 2
    if background is None or fg_weight <= 0:
        return err.mean()
    w = 1.0 + fg_weight * (targets - background).abs().mean(dim=-3, keepdim=True)
    return (err * w).sum() / (w.sum() * err.shape[-3])


def _decoder_inputs(checkpoint: Path, tokens: torch.Tensor, proprio: np.ndarray) -> tuple[torch.Tensor, str]:
    """What the decoder will be fed at use time: the model's reconstruction ``f_dec(q(x))`` of the tokens.

    Rollout strips decode ``decode_embedding(z)``, which is smoother than the frozen tokens; a
    decoder fitted on the raw tokens draws small objects faintly from it. Models without an
    embedding decoder (the w/o L_rec ablation) keep the raw tokens. Returns ``(inputs, source)``.
    """
    from tcwm_gym.world_model.api import load_world_model

    wm = load_world_model(checkpoint, load_encoder=False)
    if wm.method != "dinowm" and wm.model.decoder is None:
        return tokens, "tokens"
    with torch.inference_mode():
        out = [wm.decode_embedding(wm.encode_tokens(tokens[s : s + 512], proprio[s : s + 512])).float()
               for s in range(0, len(tokens), 512)]
    return torch.cat(out).clone(), "reconstructed" if wm.method != "dinowm" else "tokens"


def train_visual_decoder(
    checkpoints: list[Path],
    dataset: str | Path,
    cache: str | Path,
    train_episodes: list[int],
    steps: int = 300,
    image_size: int = 64,
    channels: int = 64,
    batch_size: int = 64,
    lr: float = 2e-3,
    seed: int = 0,
    progress: bool = True,
    fg_weight: float = 30.0,
) -> dict[str, float]:
    """Fit a :class:`VisualDecoder` and add it to each checkpoint in ``checkpoints``.

    ``fg_weight`` up-weights pixels that differ from the mean training frame (see :func:`visual_loss`).

    Returns:
        ``{"vis_mse": final training MSE}``.
    """
    with OfflineDataset(dataset) as ds, EmbeddingCache(cache, dataset=ds) as emb:
        # A bounded sample of training frames keeps this step to seconds on a CPU.
        rng = np.random.default_rng(seed)
        toks, props, imgs = [], [], []
        per_ep = max(1, 2048 // max(1, len(train_episodes)))
        for i in train_episodes:
            t = emb.tokens(ds.names[i])
            sel = np.sort(rng.choice(len(t), size=min(per_ep, len(t)), replace=False))
            toks.append(t[sel])
            props.append(ds.episode(i, keys=("proprio",))["proprio"][sel])
            imgs.append(resize_frames(ds.group(i)["obs/rgb"][sel], image_size))
        tokens, source = _decoder_inputs(checkpoints[-1], torch.from_numpy(np.concatenate(toks)).float(),
                                         np.concatenate(props))
        frames = torch.cat(imgs)
        background = frames.mean(dim=0)
        torch.manual_seed(seed)
        dec = VisualDecoder(tokens.shape[-1], tokens.shape[-2], image_size=image_size, channels=channels)
        opt = torch.optim.Adam(dec.parameters(), lr=lr)
        loss = torch.tensor(float("nan"))
        for _ in tqdm(range(steps), desc="visual decoder", disable=not progress):
            idx = torch.from_numpy(rng.integers(0, len(tokens), size=min(batch_size, len(tokens))))
            loss = visual_loss(dec, tokens[idx], frames[idx], background, fg_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    state = {VIS_PREFIX + k: v for k, v in dec.state_dict().items()}
    for ck in checkpoints:
        weights, head = read_checkpoint(ck)
        weights = {k: v for k, v in weights.items() if not k.startswith(VIS_PREFIX)}
        head["visual_decoder"] = {"image_size": image_size, "channels": channels, "steps": steps,
                                  "fg_weight": fg_weight, "input": source, "train_loss": float(loss.detach())}
        head.pop("format", None)
        save_checkpoint(ck, {**weights, **state}, head)
    log.info("visual decoder: %d steps, train mse %.4f", steps, float(loss.detach()))
    return {"vis_mse": float(loss.detach())}
