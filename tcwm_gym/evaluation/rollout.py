"""The validation pass of ``tcwm eval``: encode held-out episodes and roll the model out open loop.

A rollout window follows :class:`~tcwm_gym.world_model.windows.WindowSampler`'s convention:
``num_hist`` history frames spaced ``frameskip`` env steps apart, then horizon ``k`` targets
the frame ``frameskip * k`` env steps after the last history frame; the action of each model
step is the concatenation of its ``frameskip`` env actions (raw; the API normalises them).
A window starting at ``t`` in an episode of length ``L`` reaches horizon
``min(K, (L - 1 - t) // frameskip - num_hist + 1)``; horizons beyond that are masked out.

Episodes are streamed one at a time, so memory is bounded by one episode plus one batch of
windows, whatever the dataset size.

Rollout *targets* are always the latents of the cached (clean) tokens. The *history* the model
starts from can instead be re-encoded from the episode's frames (``reencode=``), which is how
the robustness check feeds it perturbed inputs (:mod:`tcwm_gym.evaluation.robustness`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache
from tcwm_gym.world_model.api import TCWMWorldModel
from tcwm_gym.evaluation.metrics import psnr, ssim
from tcwm_gym.evaluation.probes import RidgeProbe, mean_r2, r2_per_dim, rmse
from tcwm_gym.evaluation.visual import resize_frames
from tcwm_gym.world_model.heads import VisualDecoder

__all__ = ["FrameSet", "ValidationPass", "Reencoder", "episode_targets", "encode_episode", "can_decode_images",
           "rollout_table", "nanmean"]

Reencoder = Callable[[int, np.ndarray, np.ndarray, np.ndarray], torch.Tensor]
"""``(episode index, frame indices (M,), frames uint8 (M, H, W, 3), raw proprio (M, P)) -> latents (M, N, d)``."""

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
        reencode: when given, the history frames of every window are encoded from the
            episode's frames by this function instead of taken from the cached tokens.
    """

    def __init__(self, wm: TCWMWorldModel, horizons: int, windows: dict[int, list[tuple[int, int, int]]],
                 strip_ids: set[int], reencode: Reencoder | None = None) -> None:
        self.wm, self.k = wm, int(horizons)
        self.windows, self.strip_ids, self.reencode = windows, strip_ids, reencode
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
                z_in = self._history_latents(z, rgb, ep["proprio"], wins, int(i))
                for wid, t, reach in wins:
                    self._add_window(wid, t, reach, z_in, z, ep["actions"], targets, rgb)
        self._flush()

    def _history_latents(self, z: torch.Tensor, rgb: np.ndarray, proprio: np.ndarray,
                         wins: list[tuple[int, int, int]], episode: int) -> torch.Tensor:
        """Latents the windows start from: ``z`` itself, or with the history frames re-encoded."""
        if self.reencode is None:
            return z
        idx = np.unique(np.concatenate([t + self.fs * np.arange(self.h) for _, t, _ in wins]))
        z_in = z.clone()
        z_in[torch.from_numpy(idx)] = self.reencode(episode, idx, rgb[idx], proprio[idx]).to(z.dtype)
        return z_in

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
    def _add_window(self, wid: int, t: int, reach: int, z_in: torch.Tensor, z: torch.Tensor, actions: np.ndarray,
                    targets: dict[str, np.ndarray], rgb: np.ndarray) -> None:
        h, fs, k = self.h, self.fs, self.k
        last = t + fs * (h - 1)
        tgt = np.minimum(last + fs * np.arange(1, k + 1), len(z) - 1)  # clipped; masked beyond reach
        self.pending.append({
            "id": wid, "reach": reach, "z_hist": z_in[t + fs * np.arange(h)], "z_true": z[tgt],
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


def nanmean(x: Any) -> float:
    """Mean of the finite entries (NaN when there are none, or for ``None``)."""
    if x is None:
        return float("nan")
    x = np.asarray(x, dtype=np.float64)
    return float(x[np.isfinite(x)].mean()) if np.isfinite(x).any() else float("nan")


def rollout_table(val: ValidationPass, probes: dict[str, RidgeProbe]) -> dict[str, Any]:
    """Per-horizon metrics of a finished pass over the windows that reach each horizon (NaN where none do).

    ``state_r2`` / ``state_rmse`` apply each state probe (fitted on encoded training latents)
    to the *predicted* pooled latents; ``state_r2_per_dim[g][h]`` is the R² of each dim of group
    ``g`` at horizon ``h + 1`` (``state_r2`` is their mean over the non-constant dims).
    """
    res, k = val.results(), val.k
    nan = [float("nan")] * k
    table: dict[str, Any] = {"horizon": list(range(1, k + 1)), "env_steps": [val.fs * h for h in range(1, k + 1)],
                             "n_windows": [0] * k, "latent_nmse": list(nan), "latent_nmse_copy_last": list(nan),
                             "state_r2": {g: list(nan) for g in probes}, "state_rmse": {g: list(nan) for g in probes},
                             "state_r2_per_dim": {g: [[] for _ in range(k)] for g in probes},
                             "ssim": list(nan), "psnr": list(nan), "ssim_ceiling": list(nan), "psnr_ceiling": list(nan)}
    if not res:
        return table
    var = val.latent_var
    for h in range(k):
        m = res["mask"][:, h]
        table["n_windows"][h] = int(m.sum())
        if not m.any():
            continue
        table["latent_nmse"][h] = float(res["mse"][m, h].mean() / var)
        table["latent_nmse_copy_last"][h] = float(res["mse_copy"][m, h].mean() / var)
        for g, probe in probes.items():
            pred, true = probe.predict(res["pred_pooled"][m, h]), res["t_" + g][m, h]
            per_dim = r2_per_dim(true, pred)
            table["state_r2_per_dim"][g][h] = per_dim.tolist()
            table["state_r2"][g][h] = mean_r2(per_dim)
            table["state_rmse"][g][h] = rmse(true, pred)
        for key in ("ssim", "psnr", "ssim_ceiling", "psnr_ceiling"):
            table[key][h] = nanmean(res[key][m, h])
    return table
