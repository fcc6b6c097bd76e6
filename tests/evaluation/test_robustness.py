"""``tcwm eval --robustness``: the held-out rollouts again from perturbed, re-encoded input frames."""

from __future__ import annotations

import json
import math

import pytest
from conftest import write_dot_dataset

from tcwm_gym.cli import main
from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.errors import CheckpointError
from tcwm_gym.evaluation import perturb
from tcwm_gym.evaluation.evaluate import evaluate
from tcwm_gym.evaluation.robustness import CONDITIONS, relative_change, robustness_check
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.train import TrainConfig, train

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)
K = 3


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("robust")
    data = write_dot_dataset(root / "dots.h5", episodes=6, length=24, size=16)
    cache = embed_dataset(data, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    cfg = TrainConfig(dataset=str(data), cache=str(cache), out=str(root / "run"), steps=300, batch_size=8,
                      val_batches=1, val_fraction=0.34, vis_steps=20, log_every=100)
    train(cfg, SMALL, progress=False)
    ckpt = root / "run" / "best.safetensors"
    return data, cache, ckpt, evaluate(ckpt, data, horizons=K, max_windows=16, progress=False, robustness=True)


def test_clean_condition_reproduces_the_cached_rollouts(run):
    _, _, _, m = run
    rob = m["robustness"]
    assert list(rob["conditions"]) == list(CONDITIONS) and rob["seed"] == 0
    assert rob["clean_token_max_abs_diff"] < 1e-3  # the loaded encoder made the cache
    clean = rob["conditions"]["clean"]
    assert clean["n_windows"] == m["rollout"]["n_windows"]
    assert clean["latent_nmse"] == pytest.approx(m["rollout"]["latent_nmse"], rel=1e-3)
    assert clean["ssim"] == pytest.approx(m["rollout"]["ssim"], rel=1e-3)
    assert clean["proprio_r2"] == pytest.approx(m["rollout"]["state_r2"]["proprio"], rel=1e-3, abs=1e-3)


def test_perturbations_change_every_metric_and_are_summarised(run):
    _, _, _, m = run
    rob = m["robustness"]
    for kind in perturb.PERTURBATIONS:
        for metric, change in rob["relative_change"][kind].items():
            assert math.isfinite(change) and change != 0.0, (kind, metric)
            mean = rob["mean_over_horizons"]
            assert change == pytest.approx((mean[kind][metric] - mean["clean"][metric]) / abs(mean["clean"][metric]))
    assert rob["relative_change"]["noise"]["latent_nmse"] > 0  # noisy inputs give worse predictions
    assert m["summary"]["robustness_relative_change"] == rob["relative_change"]


def test_the_drop_grows_with_the_corruption(run, tmp_path, monkeypatch):
    data, _, ckpt, m = run
    monkeypatch.setattr(perturb, "NOISE_SIGMA", 0.6)
    loud = evaluate(ckpt, data, out_dir=tmp_path, horizons=K, max_windows=16, progress=False, robustness=True,
                    figures=False)
    small, large = m["robustness"]["relative_change"]["noise"], loud["robustness"]["relative_change"]["noise"]
    assert large["latent_nmse"] > 2 * small["latent_nmse"] > 0
    assert loud["robustness"]["relative_change"]["jitter"] == m["robustness"]["relative_change"]["jitter"]


def test_files_and_determinism(run, tmp_path):
    data, _, ckpt, m = run
    out = ckpt.parent / "eval"
    assert m["files"]["robustness_csv"] == str(out / "robustness.csv")
    rows = (out / "robustness.csv").read_text().splitlines()
    assert rows[0] == "condition,horizon,n_windows,latent_nmse,ssim,proprio_r2" and len(rows) == 1 + 3 * K
    assert (out / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    on_disk = json.loads((out / "metrics.json").read_text())
    assert "examples" not in on_disk["robustness"] and on_disk["robustness"]["seed"] == 0
    # the same through the CLI: same numbers, no figures
    argv = ["eval", str(ckpt), str(data), "--out", str(tmp_path), "--horizons", str(K), "--max-windows", "16",
            "--robustness", "--no-figures", "--no-progress"]
    assert main(argv) == 0
    again = json.loads((tmp_path / "metrics.json").read_text())
    assert again["robustness"] == on_disk["robustness"] and not list(tmp_path.glob("*.png"))


def test_without_the_flag_no_encoder_is_needed_and_the_check_refuses_one_missing(run):
    data, cache, ckpt, _ = run
    wm = load_world_model(ckpt, load_encoder=False)
    with OfflineDataset(data) as ds, EmbeddingCache(cache, dataset=ds) as emb:
        with pytest.raises(CheckpointError, match="load the model with its encoder") as err:
            robustness_check(wm, ds, emb, wm.header["train"]["val_episodes"], {}, K, {})
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="random encoder has no weights"):  # --encoder-path reaches the loader
        evaluate(ckpt, data, robustness=True, encoder_path=str(data), progress=False)
    assert relative_change([1.0, float("nan")], [2.0, 5.0]) == pytest.approx(-0.5)  # horizons both define
    assert math.isnan(relative_change([1.0], [0.0])) and relative_change([-2.0], [-1.0]) == pytest.approx(-1.0)
