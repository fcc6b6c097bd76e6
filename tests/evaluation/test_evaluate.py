"""``evaluate``: held-out rollout error, probes, utilisation, files; validation episodes only."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from conftest import write_dot_dataset

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.checkpoint import read_checkpoint, save_checkpoint
from tcwm_gym.evaluation.metrics import latent_variance
from tcwm_gym.evaluation.evaluate import evaluate
from tcwm_gym.evaluation.heldout import select_windows
from tcwm_gym.world_model.train import TrainConfig, train
from tcwm_gym.world_model.windows import group_actions, load_episodes

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)
K = 12  # longer than a 24-step episode allows at frameskip 2 (max reach 10): horizons 11, 12 are NaN


def _data(root):
    path = write_dot_dataset(root / "dots.h5", episodes=6, length=24, size=16)
    cache = embed_dataset(path, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    return path, cache


def _train(root, path, cache, method="tcwm", vis_steps=20):
    cfg = TrainConfig(dataset=str(path), cache=str(cache), out=str(root / f"run-{method}"), steps=3,
                      batch_size=8, val_batches=1, val_fraction=0.34, vis_steps=vis_steps,
                      log_every=1)
    train(cfg, {**SMALL, "method": method}, progress=False)
    return root / f"run-{method}" / "best.safetensors"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    path, cache = _data(root)
    ckpt = _train(root, path, cache)
    metrics = evaluate(ckpt, path, horizons=K, max_windows=16, seed=0, progress=False)
    return root, path, cache, ckpt, metrics


def _finite(x):
    return x is not None and math.isfinite(x)


def test_metrics_are_complete_and_finite_where_defined(run):
    _, _, _, ckpt, m = run
    for key in ("episodes", "windows", "rollout", "probes", "checks", "latent", "reconstruction", "summary", "files",
                "out_dir"):
        assert key in m
    r = m["rollout"]
    assert r["horizon"] == list(range(1, K + 1)) and r["env_steps"][0] == 2
    reach = 10  # (24 - 1 - 0) // 2 - 2 + 1
    for h in range(K):
        defined = h < reach
        assert (r["n_windows"][h] > 0) == defined
        for key in ("latent_nmse", "latent_nmse_copy_last", "ssim", "psnr", "ssim_ceiling", "psnr_ceiling"):
            assert _finite(r[key][h]) == defined, (key, h)
        for g in ("proprio", "state"):
            assert _finite(r["state_rmse"][g][h]) == defined
    assert r["n_windows"] == sorted(r["n_windows"], reverse=True)
    assert 0 <= r["ssim"][0] <= 1 and r["latent_nmse"][0] > 0
    p = m["probes"]
    assert set(p["train_to_val"]) == set(p["cv5_by_episode"]) >= {"z", "z_s", "tokens"}
    assert p["features"]["z"] == 16 and p["features"]["tokens"] == 24
    assert p["features"]["z_s"] == len(m["task_dims"]) and p["features"].get("z_c", 0) == 16 - len(m["task_dims"])
    for table in (p["train_to_val"], p["cv5_by_episode"]):
        for feat in table.values():
            assert set(feat) == {"proprio", "state"}
            assert all(_finite(s["r2"]) and _finite(s["rmse"]) for s in feat.values())
    assert p["cv5_by_episode"]["z"]["proprio"]["folds"] == 5
    u = m["latent"]
    assert 1.0 <= u["effective_rank"] <= 16 and u["dim"] == 16 and 0 <= u["collapsed_fraction"] <= 1
    assert u["std_min"] <= u["std_median"] <= u["std_max"]
    rec = m["reconstruction"]
    assert _finite(rec["embedding_nmse"]) and rec["embedding_nmse"] > 0
    assert 0 <= rec["image_ssim"] <= 1 and _finite(rec["image_psnr"])
    s = m["summary"]
    assert s["latent_nmse_h5"] == r["latent_nmse"][4] and s["state_r2_proprio_h5"] == r["state_r2"]["proprio"][4]


def test_summary_reports_the_partial_alignment_check(run):
    _, _, _, _, m = run
    a4 = m["summary"]["a4_partial_alignment"]
    cv = m["probes"]["cv5_by_episode"]
    assert a4["z_s_dims"] == len(m["task_dims"]) and a4["z_s_r2"] == cv["z_s"]["proprio"]["r2"]
    assert a4["z_s_r2_per_dim"] == pytest.approx(a4["z_s_r2"] / a4["z_s_dims"])
    if a4["z_c_dims"]:
        assert a4["z_c_r2_per_dim"] == pytest.approx(cv["z_c"]["proprio"]["r2"] / a4["z_c_dims"])


def test_partial_alignment_without_a_split_is_nan():
    from tcwm_gym.evaluation.checks import partial_alignment

    a4 = partial_alignment({"z": {"proprio": {"r2": 0.9, "dims": 16}}})
    assert a4["z_s_dims"] == a4["z_c_dims"] == 0 and math.isnan(a4["z_s_r2"]) and math.isnan(a4["z_c_r2_per_dim"])


def test_only_validation_episodes_are_evaluated(run):
    _, path, _, ckpt, m = run
    _, header = read_checkpoint(ckpt)
    with OfflineDataset(path) as ds:
        val = [ds.names[i] for i in header["train"]["val_episodes"]]
        tr = [ds.names[i] for i in header["train"]["train_episodes"]]
        lengths = dict(zip(ds.names, ds.lengths))
    assert len(val) == 2 and m["episodes"]["val"] == val and m["episodes"]["probe_train"] == tr
    wins = m["windows"]["evaluated"]
    assert len(wins) == m["windows"]["count"] == 16
    assert {w[0] for w in wins} == set(val) and not {w[0] for w in wins} & set(tr)
    assert m["episodes"]["val_frames"] == sum(lengths[n] for n in val)
    for name, t, reach in wins:  # WindowSampler's spacing: reach = last target frame inside the episode
        assert reach == min(K, (lengths[name] - 1 - t) // 2 - 2 + 1) and reach >= 1
    assert m["rollout"]["n_windows"] == [sum(r >= h for _, _, r in wins) for h in range(1, K + 1)]


def test_horizon_one_error_matches_the_training_window_convention(run):
    """Recompute latent NMSE at horizon 1 with windows.py's grouping and normalised actions."""
    _, path, cache, ckpt, m = run
    wm = load_world_model(ckpt, load_encoder=False)
    h, fs = 2, 2
    with OfflineDataset(path) as ds, EmbeddingCache(cache, dataset=ds) as emb:
        idx = np.asarray(wm.header["train"]["val_episodes"])
        eps = {e.name: e for e in load_episodes(ds, emb, idx)}
    with torch.inference_mode():
        enc = {n: wm.model.encode(torch.from_numpy(e.tokens.astype(np.float32))[None],
                                  torch.from_numpy(wm.proprio_norm(e.proprio))[None])[0] for n, e in eps.items()}
        var = latent_variance(torch.cat(list(enc.values())).numpy())
        errs = []
        for name, t, _ in m["windows"]["evaluated"]:
            e, z = eps[name], enc[name]
            a = torch.from_numpy(group_actions(wm.action_norm(e.actions), t, fs, h))[None]
            pred = wm.model.rollout(z[t + fs * np.arange(h)][None], a[:, h - 1:], a_hist=a[:, : h - 1])
            errs.append(float(((pred[0, 0] - z[t + fs * h]) ** 2).mean()))
    assert m["rollout"]["latent_nmse"][0] == pytest.approx(np.mean(errs) / var, rel=1e-4)


def test_output_files(run):
    _, _, _, ckpt, m = run
    out = ckpt.parent / "eval"
    assert m["out_dir"] == str(out)
    names = ("metrics.json", "rollout.csv", "probes.csv", "proprio_dims.csv", "rollout_strip.png",
             "rollout_error.png", "training_curves.png", "latent_std.png", "assumption_checks.png", "proprio_dims.png")
    for n in names:
        assert (out / n).stat().st_size > 0, n
    assert not list(out.glob("*.tmp"))
    import matplotlib.image as mpimg

    for n in names[4:]:
        assert (out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(out / n)
        assert img.ndim == 3 and img.shape[0] > 50 and img.shape[1] > 50 and img.std() > 0
    def no_nan(c):
        raise AssertionError(f"{c} in metrics.json")

    on_disk = json.loads((out / "metrics.json").read_text(), parse_constant=no_nan)
    assert on_disk["rollout"]["latent_nmse"][K - 1] is None and on_disk["windows"] == m["windows"]
    assert on_disk["rollout"]["latent_nmse"][0] == pytest.approx(m["rollout"]["latent_nmse"][0])
    rows = (out / "rollout.csv").read_text().splitlines()
    assert len(rows) == K + 1 and rows[0].startswith("horizon,env_steps,n_windows,latent_nmse")
    assert "r2_proprio" in rows[0] and "ssim" in rows[0]
    probes = (out / "probes.csv").read_text().splitlines()
    assert probes[0] == "protocol,features,target,r2,r2_std,rmse,dims"
    assert any(r.startswith("train_to_val,z_s,proprio") for r in probes)
    assert any(r.startswith("cv5_by_episode,tokens,state") for r in probes)
    dims = (out / "proprio_dims.csv").read_text().splitlines()
    assert dims[0] == "dim,name,heldout_std,encoded_r2,r2_h1,r2_h5" and dims[1].startswith("0,x,")
    assert len(dims) == 1 + 4  # the wall's x, y, vx, vy


def test_proprio_r2_per_dim_averages_to_the_headline(run):
    _, _, _, _, m = run
    r, t = m["rollout"], m["proprio_dims"]
    assert t["names"] == ["x", "y", "vx", "vy"]
    for h in (1, 5):
        per_dim = np.array(r["state_r2_per_dim"]["proprio"][h - 1], dtype=float)
        assert r["state_r2"]["proprio"][h - 1] == pytest.approx(np.nanmean(per_dim))
        assert t[f"predicted_r2_h{h}"] == pytest.approx(per_dim.tolist(), nan_ok=True)
        assert m["summary"][f"state_r2_proprio_median_h{h}"] == pytest.approx(np.nanmedian(per_dim))
    enc = m["probes"]["train_to_val"]["z"]["proprio"]
    assert np.nanmean(enc["r2_per_dim"]) == pytest.approx(enc["r2"])
    worst = m["summary"]["proprio_worst_dims_h1"]
    assert worst[0]["r2"] == pytest.approx(np.nanmin(r["state_r2_per_dim"]["proprio"][0]))


def test_deterministic_under_seed(run, tmp_path):
    _, path, _, ckpt, _ = run
    kw = dict(horizons=2, max_windows=8, seed=3, progress=False, figures=False)
    a = evaluate(ckpt, path, out_dir=tmp_path / "a", **kw)
    b = evaluate(ckpt, path, out_dir=tmp_path / "b", **kw)
    for key in ("windows", "rollout", "probes", "latent", "reconstruction"):
        assert json.dumps(a[key]) == json.dumps(b[key])
    assert json.dumps(a["checks"]) == json.dumps(b["checks"])
    assert not (tmp_path / "a" / "rollout_strip.png").exists() and (tmp_path / "a" / "metrics.json").exists()
    assert not (tmp_path / "a" / "robustness.csv").exists() and "robustness" not in a
    lengths = np.array([24, 24])
    w3 = select_windows(lengths, 2, 2, 2, 8, np.random.default_rng(3))
    assert w3 == select_windows(lengths, 2, 2, 2, 8, np.random.default_rng(3))
    assert w3 != select_windows(lengths, 2, 2, 2, 8, np.random.default_rng(4))
    assert select_windows(np.array([4]), 2, 2, 2, 8, np.random.default_rng(0)) == []  # too short for one step


def test_mismatches_raise_one_line_value_errors(run, tmp_path):
    root, path, cache, ckpt, _ = run
    state, header = read_checkpoint(ckpt)
    header.pop("format")
    header["task"] = "pointmaze"
    other = save_checkpoint(tmp_path / "other.safetensors", state, header)
    with pytest.raises(ValueError, match="task 'wall' but .* trained on 'pointmaze'") as err:
        evaluate(other, path, cache=cache, progress=False)
    assert "\n" not in str(err.value)
    foreign = write_dot_dataset(tmp_path / "foreign.h5", episodes=6, length=24, size=16, seed=1)
    with pytest.raises(ValueError, match="not the dataset"):
        evaluate(ckpt, foreign, cache=cache, progress=False)
    wide = embed_dataset(path, load_encoder("random", dim=32, grid=2, input_size=16, seed=0),
                         out=tmp_path / "wide.emb.h5", progress=False)
    with pytest.raises(ValueError, match="pass that encoder's cache"):
        evaluate(ckpt, path, cache=wide, progress=False)
    with pytest.raises(ValueError, match="must be >= 1"):
        evaluate(ckpt, path, horizons=0, progress=False)


@pytest.mark.parametrize("method", ["dinowm", "muzero"])
def test_baselines_skip_what_they_do_not_define(run, method):
    root, path, cache, _, _ = run
    ckpt = _train(root, path, cache, method=method)
    m = evaluate(ckpt, path, horizons=2, max_windows=8, progress=False, figures=method == "muzero", robustness=True)
    assert math.isnan(m["reconstruction"]["embedding_nmse"])
    assert "z_s" not in m["probes"]["train_to_val"] and "tokens" in m["probes"]["train_to_val"]
    # A1 / A2 compare any latent with the frozen embedding; A4 needs a z^s block
    assert _finite(m["checks"]["a1_sensitivity"]["median"]) and _finite(m["checks"]["a2_geometry"]["spearman"])
    assert math.isnan(m["checks"]["a4_partial_alignment"]["z_s_r2"]) and m["probes"]["z_s_source"] == "none"
    change = m["robustness"]["relative_change"]["noise"]
    assert _finite(change["latent_nmse"]) and _finite(change["ssim"]) == (method == "dinowm")
    assert _finite(m["rollout"]["latent_nmse"][0]) and _finite(m["latent"]["effective_rank"])
    # dinowm decodes its (joint-embedding) latent; muzero has no embedding read-out
    assert _finite(m["rollout"]["ssim"][0]) == (method == "dinowm")
    if method == "muzero":  # the strip without decoded frames still shows the ground truth
        assert (ckpt.parent / "eval" / "rollout_strip.png").stat().st_size > 0
