"""The validation pass of ``tcwm eval``: encode held-out episodes and roll the model out open loop.

A rollout window follows :class:`~tcwm_gym.world_model.windows.WindowSampler`'s convention:
``num_hist`` history frames spaced ``frameskip`` env steps apart, then horizon ``k`` targets
the frame ``frameskip * k`` env steps after the last history frame; the action of each model
step is the concatenation of its ``frameskip`` env actions (raw; the API normalises them).
A window starting at ``t`` in an episode of length ``L`` reaches horizon
``min(K, (L - 1 - t) // frameskip - num_hist + 1)``; horizons beyond that are masked out.

Episodes are streamed one at a time, so memory is bounded by one episode plus one batch of
windows, whatever the dataset size.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache
from tcwm_gym.world_model.api import TCWMWorldModel
from tcwm_gym.evaluation.metrics import psnr, ssim
from tcwm_gym.world_model.heads import VisualDecoder
from tcwm_gym.evaluation.visual import resize_frames

__all__ = ["FrameSet", "ValidationPass", "episode_targets", "encode_episode", "can_decode_images"]

ENCODE_CHUNK = 256
ROLLOUT_BATCH = 64


@dataclass
class FrameSet:
    """Per-frame pooled features and probe targets of a set of frames."""

    z: list[np.ndarray] = field(default_factory=list)
    tokens: list[np.ndarray] = field(default_factory=list)
    targets: dict[str, list[np.ndarray]] = field(default_factory=dict)
    episode: list[np.ndarray] = field(default_factory=list)

    def add(self, z: np.ndarray, tokens: np.ndarray, targets: dict[str, np.ndarray], episode: int) -> None:
        self.z.append(z)
        self.tokens.append(tokens)
        for k, v in targets.items():
            self.targets.setdefault(k, []).append(v)
        self.episode.append(np.full(len(z), episode, dtype=np.int64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """``(z (M, d), tokens (M, D), {target: (M, k)}, episode (M,))``."""
        return (np.concatenate(self.z), np.concatenate(self.tokens),
                {k: np.concatenate(v) for k, v in self.targets.items()}, np.concatenate(self.episode))


def episode_targets(ds: OfflineDataset, i: int, proprio: np.ndarray) -> dict[str, np.ndarray]:
    """Probe targets of episode ``i``: ``proprio``, each probe group, and the full sim ``state``."""
    groups = ds.probes(i)
    out = {"proprio": np.asarray(groups.get("proprio", proprio), np.float64)}
    out.update({name: np.asarray(arr, np.float64) for name, arr in sorted(groups.items()) if name != "proprio"})
    out.setdefault("state", np.asarray(ds.episode(i, keys=("states",))["states"], np.float64))
    return out


def encode_episode(wm: TCWMWorldModel, tokens: np.ndarray, proprio: np.ndarray) -> torch.Tensor:
    """Latents ``(L, N, d)`` of an episode's cached tokens ``(L, N, D)`` and raw proprio ``(L, P)``."""
    out = [wm.encode_tokens(torch.from_numpy(tokens[s : s + ENCODE_CHUNK]).to(wm.device), proprio[s : s + ENCODE_CHUNK])
           for s in range(0, len(tokens), ENCODE_CHUNK)]
    return torch.cat(out)


def can_decode_images(wm: TCWMWorldModel) -> bool:
    """Whether ``decode_image`` is defined: a visual decoder and an embedding read-out (not muzero / w/o L_rec)."""
    return wm.visual_decoder is not None and (wm.method == "dinowm" or wm.model.decoder is not None)


def _grouped(actions: np.ndarray, start: int, fs: int, count: int) -> np.ndarray:
    """``count`` model-step actions from env step ``start``, zero-padded past the episode end."""
    a = actions[start : start + fs * count]
    pad = fs * count - len(a)
    if pad > 0:
        a = np.concatenate([a, np.zeros((pad, actions.shape[1]), actions.dtype)])
    return a.reshape(count, fs * actions.shape[1])


class ValidationPass:
    """Streams validation episodes: frame statistics, then batched open-loop rollouts.

    Args:
        wm: the loaded model.
        horizons: K, the longest horizon (model steps).
        windows: ``{episode position: [(window id, start, reach), ...]}``.
        strip_ids: window ids whose frames are kept for the rollout strip.
    """

    def __init__(self, wm: TCWMWorldModel, horizons: int, windows: dict[int, list[tuple[int, int, int]]],
                 strip_ids: set[int]) -> None:
        self.wm, self.k = wm, int(horizons)
        self.windows, self.strip_ids = windows, strip_ids
        self.h, self.fs = wm.cfg.num_hist, wm.frameskip
        self.decode = can_decode_images(wm)
        self.size = int(wm.header["visual_decoder"]["image_size"]) if self.decode else None
        self.rec = wm.method == "tcwm" and wm.model.decoder is not None
        self.frames = FrameSet()
        self.z_sum = self.z_sq = self.t_sum = self.t_sq = None
        self.n_frames = 0
        self.rec_sse, self.rec_count = 0.0, 0
        self.pending: list[dict[str, object]] = []
        self.rows: dict[str, list[np.ndarray]] = {}
        self.strip: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}
        self._results: dict[str, np.ndarray] | None = None

    # -- frames ------------------------------------------------------------------------------
    def run(self, ds: OfflineDataset, emb: EmbeddingCache, episodes: np.ndarray, progress: bool) -> None:
        for j, i in enumerate(tqdm(episodes, desc="eval: validation episodes", disable=not progress)):
            ep = ds.episode(int(i), keys=("proprio", "actions"))
            tokens = emb.tokens(ds.names[int(i)])
            z = encode_episode(self.wm, tokens, ep["proprio"])
            targets = episode_targets(ds, int(i), ep["proprio"])
            self.frames.add(self.wm.pooled(z).cpu().numpy(), tokens.mean(axis=1), targets, int(i))
            self._moments(z, tokens)
            if self.rec:
                x_hat = self.wm.decode_embedding(z).cpu().numpy()
                self.rec_sse += float(((x_hat.astype(np.float64) - tokens) ** 2).sum())
                self.rec_count += tokens.size
            wins = self.windows.get(j, [])
            if wins:
                rgb = ds.group(int(i))["obs/rgb"][()]
                for wid, t, reach in wins:
                    self._add_window(wid, t, reach, z, ep["actions"], targets, rgb)
        self._flush()

    def _moments(self, z: torch.Tensor, tokens: np.ndarray) -> None:
        zz = z.double().cpu().numpy()
        tt = tokens.astype(np.float64)
        if self.z_sum is None:
            self.z_sum, self.z_sq = np.zeros(zz.shape[1:]), np.zeros(zz.shape[1:])
            self.t_sum, self.t_sq = np.zeros(tt.shape[1:]), np.zeros(tt.shape[1:])
        self.z_sum += zz.sum(0)
        self.z_sq += (zz ** 2).sum(0)
        self.t_sum += tt.sum(0)
        self.t_sq += (tt ** 2).sum(0)
        self.n_frames += len(zz)

    @staticmethod
    def _var(s: np.ndarray | None, sq: np.ndarray | None, n: int) -> float:
        if s is None or n < 2:
            return float("nan")
        mean = s / n
        return float(np.maximum(sq / n - mean ** 2, 0.0).mean())

    @property
    def latent_var(self) -> float:
        """Mean per-(patch, channel) variance of the encoded validation latents."""
        return self._var(self.z_sum, self.z_sq, self.n_frames)

    @property
    def token_var(self) -> float:
        return self._var(self.t_sum, self.t_sq, self.n_frames)

    @property
    def embedding_nmse(self) -> float:
        """MSE of ``decode_embedding(z)`` to the true tokens over their variance (NaN without a decoder)."""
        if not self.rec or self.rec_count == 0:
            return float("nan")
        return self.rec_sse / self.rec_count / self.token_var

    # -- windows -------------------------------------------------------------------------------
    def _add_window(self, wid: int, t: int, reach: int, z: torch.Tensor, actions: np.ndarray,
                    targets: dict[str, np.ndarray], rgb: np.ndarray) -> None:
        h, fs, k = self.h, self.fs, self.k
        last = t + fs * (h - 1)
        tgt = np.minimum(last + fs * np.arange(1, k + 1), len(z) - 1)  # clipped; masked beyond reach
        self.pending.append({
            "id": wid, "reach": reach, "z_hist": z[t + fs * np.arange(h)], "z_true": z[tgt],
            "a_hist": _grouped(actions, t, fs, h - 1), "a_fut": _grouped(actions, last, fs, k),
            "targets": {g: v[tgt] for g, v in targets.items()}, "frames": rgb[np.r_[last, tgt]],
        })
        if len(self.pending) >= ROLLOUT_BATCH:
            self._flush()

    def _flush(self) -> None:
        if not self.pending:
            return
        wm, p = self.wm, self.pending
        self.pending = []
        z_hist = torch.stack([w["z_hist"] for w in p])
        z_true = torch.stack([w["z_true"] for w in p])
        a_hist = np.stack([w["a_hist"] for w in p]) if self.h > 1 else None
        pred = wm.rollout(z_hist, np.stack([w["a_fut"] for w in p]), a_hist=a_hist)
        mask = np.arange(self.k)[None] < np.array([w["reach"] for w in p])[:, None]
        row = {
            "id": np.array([w["id"] for w in p]), "mask": mask,
            "mse": ((pred - z_true) ** 2).flatten(2).mean(-1).double().cpu().numpy(),
            "mse_copy": ((z_hist[:, -1:] - z_true) ** 2).flatten(2).mean(-1).double().cpu().numpy(),
            "pred_pooled": wm.pooled(pred).cpu().numpy(),
        }
        for g in p[0]["targets"]:
            row["t_" + g] = np.stack([w["targets"][g] for w in p])
        frames = np.stack([w["frames"] for w in p])  # (B, 1 + K, H, W, 3): context frame, then targets
        nan = np.full(mask.shape, np.nan)
        row.update(ssim=nan.copy(), psnr=nan.copy(), ssim_ceiling=nan.copy(), psnr_ceiling=nan.copy())
        if self.decode:
            b, c = frames.shape[:2]
            gt = VisualDecoder.to_uint8(resize_frames(frames.reshape(b * c, *frames.shape[2:]), self.size)).numpy()
            gt = gt.reshape(b, c, *gt.shape[1:])
            m, mt = mask, torch.from_numpy(mask).to(pred.device)
            dec, ceil = wm.decode_image(pred[mt]), wm.decode_image(z_true[mt])  # only frames within reach
            row["ssim"][m], row["psnr"][m] = ssim(dec, gt[:, 1:][m]), psnr(dec, gt[:, 1:][m])
            row["ssim_ceiling"][m], row["psnr_ceiling"][m] = ssim(ceil, gt[:, 1:][m]), psnr(ceil, gt[:, 1:][m])
        for n, w in enumerate(p):
            if w["id"] in self.strip_ids:  # context frame (decoded: its reconstruction), then each horizon
                r = int(w["reach"])
                shown = wm.decode_image(torch.cat([z_hist[n, -1:], pred[n, :r]])) if self.decode else None
                self.strip[int(w["id"])] = (gt[n, : r + 1] if self.decode else frames[n, : r + 1], shown)
        for key, val in row.items():
            self.rows.setdefault(key, []).append(val)

    def results(self) -> dict[str, np.ndarray]:
        """Per-window arrays in window-id order (empty dict when no window was evaluated)."""
        if not self.rows:
            return {}
        if self._results is None:
            out = {k: np.concatenate(v) for k, v in self.rows.items()}
            order = np.argsort(out["id"])
            self._results = {k: v[order] for k, v in out.items()}
        return self._results
