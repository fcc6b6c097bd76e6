"""The paper's assumption checks A1 / A2 / A4: the statistics, and that each can fail on a real model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import write_dot_dataset

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.evaluation.checks import geometry, partial_alignment, pearson, sensitivity, spearman
from tcwm_gym.evaluation.evaluate import evaluate
from tcwm_gym.evaluation.rollout import encode_episode
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.train import TrainConfig, train

# Long enough (about 5 s each) for L_align to concentrate the proprio information in z^s.
ALIGNED = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
               proprio_emb_dim=4, action_emb_dim=4, lambda_align=1.0, zs_select="group")
STEPS = 1000


# -- the statistics on synthetic data -------------------------------------------------------------
def test_sensitivity_of_a_linear_map_is_its_scale_and_pairs_stay_in_one_episode():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 5))
    ep = np.repeat([0, 1, 2], 20)
    stats, ratio = sensitivity(x, x / 3.0, ep, gap=2)
    assert stats["pairs"] == 3 * 18 and len(ratio) == 54 and stats["gap"] == 2
    assert stats["median"] == pytest.approx(3.0) and stats["spread"] == pytest.approx(1.0)
    assert stats["zero_dz_fraction"] == 0.0 and stats["static_pairs"] == 0
    capped, _ = sensitivity(x, x, ep, gap=1, max_pairs=10, seed=1)
    assert capped["pairs"] == 10 and capped == sensitivity(x, x, ep, gap=1, max_pairs=10, seed=1)[0]
    with pytest.raises(ValueError, match="gap >= 1"):
        sensitivity(x, x, ep, gap=0)


def test_sensitivity_flags_a_latent_that_does_not_move_with_the_frames():
    x = np.random.default_rng(1).normal(size=(40, 4))
    z = np.repeat(np.random.default_rng(2).normal(size=(4, 3)), 10, axis=0)  # piecewise constant
    stats, ratio = sensitivity(x, z, np.zeros(40, int), gap=1)
    assert stats["zero_dz_fraction"] == pytest.approx(36 / 39) and len(ratio) == 3
    dead, _ = sensitivity(x, np.zeros((40, 3)), np.zeros(40, int), gap=1)
    assert dead["zero_dz_fraction"] == 1.0 and math.isnan(dead["median"])
    still, _ = sensitivity(np.zeros((40, 4)), np.zeros((40, 3)), np.zeros(40, int), gap=1)
    assert still["static_pairs"] == 39 and math.isnan(still["zero_dz_fraction"])


def test_rank_correlations_agree_with_scipy_including_ties():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 6, 300).astype(float), rng.normal(size=300)
    b = a + b
    assert spearman(a, b) == pytest.approx(stats.spearmanr(a, b).statistic, abs=1e-12)
    assert pearson(a, b) == pytest.approx(stats.pearsonr(a, b).statistic, abs=1e-12)
    assert math.isnan(pearson(np.ones(5), np.arange(5.0))) and math.isnan(spearman([1.0], [2.0]))


def test_geometry_is_one_for_an_isometry_and_near_zero_for_unrelated_points():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(100, 6))
    rot = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    same, (dz, dx) = geometry(x, 2.0 * x @ rot, frames=64, seed=0)
    assert same["frames"] == 64 and same["pairs"] == 2016 == len(dz) == len(dx)
    assert same["spearman"] == pytest.approx(1.0) and same["pearson"] == pytest.approx(1.0)
    other, _ = geometry(x, rng.normal(size=(100, 6)), seed=0)
    assert abs(other["spearman"]) < 0.15


def test_partial_alignment_ratio_and_missing_split():
    cv = {"z_s": {"proprio": {"r2": 0.4, "dims": 4}}, "z_c": {"proprio": {"r2": 0.6, "dims": 12}}}
    a4 = partial_alignment(cv)
    assert a4["z_s_r2_per_dim"] == pytest.approx(0.1) and a4["per_dim_ratio"] == pytest.approx(2.0)
    none = partial_alignment({"z": {"proprio": {"r2": 0.9, "dims": 16}}})
    assert none["z_s_dims"] == none["z_c_dims"] == 0 and math.isnan(none["per_dim_ratio"])
    neg = partial_alignment({**cv, "z_s": {"proprio": {"r2": -0.1, "dims": 4}}})
    assert math.isnan(neg["per_dim_ratio"])


# -- on a tiny real model ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """TC-WM and its w/o-L_align ablation on one dot dataset, evaluated (checks included)."""
    root = tmp_path_factory.mktemp("checks")
    data = write_dot_dataset(root / "dots.h5", episodes=8, length=24, size=16)
    cache = embed_dataset(data, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    out = {}
    for name, over in (("tcwm", {}), ("no_align", {"use_align": False})):
        cfg = TrainConfig(dataset=str(data), cache=str(cache), out=str(root / name), steps=STEPS, batch_size=16,
                          val_batches=1, val_fraction=0.34, vis_steps=0, log_every=250)
        train(cfg, {**ALIGNED, **over}, progress=False)
        ckpt = root / name / "best.safetensors"
        out[name] = (ckpt, evaluate(ckpt, data, horizons=2, max_windows=8, progress=False, figures=name == "tcwm"))
    return data, cache, out


def _heldout_arrays(ckpt, data, cache):
    """Pooled tokens, pooled latents and episode ids of the validation frames, in order."""
    wm = load_world_model(ckpt, load_encoder=False)
    xs, zs, eps = [], [], []
    with OfflineDataset(data) as ds, EmbeddingCache(cache, dataset=ds) as emb:
        for i in wm.header["train"]["val_episodes"]:
            tok = emb.tokens(ds.names[i])
            z = encode_episode(wm, tok, ds.episode(i, keys=("proprio",))["proprio"])
            xs.append(tok.mean(axis=1))
            zs.append(wm.pooled(z).numpy())
            eps.append(np.full(len(tok), i))
    return np.concatenate(xs), np.concatenate(zs), np.concatenate(eps), wm.frameskip


def test_eval_reports_the_checks_of_its_heldout_frames(models):
    data, cache, out = models
    ckpt, m = out["tcwm"]
    x, z, ep, fs = _heldout_arrays(ckpt, data, cache)
    a1, _ = sensitivity(x, z, ep, gap=fs, seed=0)
    a2, _ = geometry(x, z, seed=0)
    assert m["checks"]["a1_sensitivity"] == pytest.approx(a1) and m["checks"]["a2_geometry"] == pytest.approx(a2)
    n_val = len(m["episodes"]["val"])  # held-out episodes of 24 frames: A1 pairs (t, t + fs), A2 <= 64 frames
    n_frames = min(64, 24 * n_val)
    assert n_val >= 2 and a1["pairs"] == n_val * (24 - fs)
    assert a2["frames"] == n_frames and a2["pairs"] == n_frames * (n_frames - 1) // 2
    s = m["summary"]
    assert s["a1_sensitivity"]["median"] == a1["median"] and s["a2_geometry"]["spearman"] == a2["spearman"]
    assert 0 < a1["p5"] < a1["median"] < a1["p95"] and a1["zero_dz_fraction"] == 0.0
    assert (ckpt.parent / "eval" / "assumption_checks.png").stat().st_size > 0


def test_a2_fails_on_a_latent_shuffled_across_frames(models):
    data, cache, out = models
    x, z, ep, fs = _heldout_arrays(out["tcwm"][0], data, cache)
    real, _ = geometry(x, z, seed=0)
    shuffled, _ = geometry(x, z[np.random.default_rng(0).permutation(len(z))], seed=0)
    assert real["spearman"] > 0.3 and abs(shuffled["spearman"]) < 0.15 and abs(shuffled["pearson"]) < 0.15
    a1, _ = sensitivity(x, z, ep, gap=fs)
    frozen, _ = sensitivity(x, np.repeat(z[::4], 4, axis=0), ep, gap=1)  # the latent updates every 4th frame
    assert a1["zero_dz_fraction"] == 0.0 and frozen["zero_dz_fraction"] > 0.5


def test_a4_zs_advantage_vanishes_without_alignment(models):
    _, _, out = models
    aligned, ablation = out["tcwm"][1], out["no_align"][1]
    assert aligned["probes"]["z_s_source"] == "task_dims" and ablation["probes"]["z_s_source"] == "first_d_s"
    a, b = aligned["checks"]["a4_partial_alignment"], ablation["checks"]["a4_partial_alignment"]
    assert a["z_s_dims"] == len(aligned["task_dims"]) >= 1 and b["z_s_dims"] == ALIGNED["d_s"]
    assert a["z_s_r2"] > b["z_s_r2"] + 0.2  # L_align puts proprio into z^s ...
    assert a["per_dim_ratio"] > 1.5 * b["per_dim_ratio"]  # ... and concentrates it there, per dim
    assert aligned["summary"]["a4_partial_alignment"] == a
