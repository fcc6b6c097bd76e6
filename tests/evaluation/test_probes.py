"""Ridge probes, by-episode folds, R², and the evaluation metric functions."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.evaluation.metrics import latent_utilisation, latent_variance, normalized_mse, psnr, ssim
from tcwm_gym.evaluation.probes import RidgeProbe, cv_probe, episode_folds, heldout_probe, r2_per_dim, r2_score, rmse


def test_ridge_recovers_a_linear_map_and_not_noise():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(1200, 12)) * rng.uniform(0.1, 10, 12)  # unequal scales: standardisation matters
    w = rng.normal(size=(12, 3))
    y = x @ w + 5.0
    res = heldout_probe(x[:900], y[:900], x[900:], y[900:])
    assert res["r2"] > 0.99 and res["dims"] == 12 and res["n_train"] == 900 and res["n_test"] == 300
    noise = heldout_probe(rng.normal(size=(900, 12)), rng.normal(size=(900, 3)),
                          rng.normal(size=(300, 12)), rng.normal(size=(300, 3)))
    assert abs(noise["r2"]) < 0.1
    # more features than samples: the dual form still fits and predicts
    xs = rng.normal(size=(20, 50))
    probe = RidgeProbe.fit(xs, xs[:, :2])
    assert probe.predict(xs).shape == (20, 2)


def test_r2_and_rmse_definitions():
    rng = np.random.default_rng(1)
    y = rng.normal(size=(100, 3))
    assert r2_score(y, y) == pytest.approx(1.0)
    assert r2_score(y, np.broadcast_to(y.mean(0), y.shape)) == pytest.approx(0.0, abs=1e-12)
    assert rmse(y, y + 2.0) == pytest.approx(2.0)
    y[:, 1] = 7.0  # a constant dim has no R² and is left out
    assert r2_score(y, y) == pytest.approx(1.0)
    assert np.isnan(r2_score(np.ones((10, 2)), np.zeros((10, 2))))


def test_episode_folds_never_share_an_episode():
    episodes = np.repeat(np.arange(13), np.random.default_rng(2).integers(3, 9, 13))
    folds = episode_folds(episodes, k=5, seed=3)
    assert len(folds) == 5
    seen = np.concatenate([te for _, te in folds])
    assert sorted(seen) == list(range(len(episodes)))  # every row is tested exactly once
    for tr, te in folds:
        assert len(te) and len(tr)
        assert not set(episodes[tr]) & set(episodes[te])
    assert len(episode_folds(np.repeat([0, 1, 2], 4), k=5)) == 3  # one fold per episode when few
    assert episode_folds(np.zeros(10, int)) == []
    assert [a.tolist() for _, a in episode_folds(episodes, seed=3)] == [a.tolist() for _, a in folds]


def test_cv_probe_by_episode():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(400, 6))
    y = x[:, :2] * 3.0
    ep = np.repeat(np.arange(10), 40)
    res = cv_probe(x, y, ep)
    assert res["folds"] == 5 and res["r2"] > 0.99 and res["r2_std"] < 0.01
    assert np.isnan(cv_probe(x, y, np.zeros(400, int))["r2"])


def test_normalized_latent_mse_is_zero_for_perfect_and_one_for_the_mean():
    z = np.random.default_rng(5).normal(size=(300, 4, 8)) * 3.0 + 1.0
    var = latent_variance(z)
    assert normalized_mse(z, z, var) == 0.0
    assert normalized_mse(np.broadcast_to(z.mean(0), z.shape), z, var) == pytest.approx(1.0)
    assert normalized_mse(z + 1.0, z, var) == pytest.approx(1.0 / var)
    with pytest.raises(ValueError, match="one shape"):
        normalized_mse(z[:2], z, var)


def test_latent_utilisation_effective_rank_and_collapse():
    rng = np.random.default_rng(6)
    iso = latent_utilisation(rng.normal(size=(4000, 8)))
    assert iso["effective_rank"] > 7.5 and iso["collapsed_fraction"] == 0.0 and iso["dim"] == 8
    low = rng.normal(size=(4000, 1)) @ rng.normal(size=(1, 8))
    low[:, :3] = 0.5  # three constant (collapsed) dims
    u = latent_utilisation(low)
    assert u["effective_rank"] < 1.1 and u["collapsed_fraction"] == pytest.approx(3 / 8)
    assert u["std_min"] == 0.0 and u["std_max"] > 0


def test_ssim_matches_skimage_and_psnr():
    metrics = pytest.importorskip("skimage.metrics")
    rng = np.random.default_rng(7)
    a = rng.integers(0, 256, (3, 20, 20, 3), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(-40, 40, a.shape), 0, 255).astype(np.uint8)
    ours = ssim(a, b)
    ref = [metrics.structural_similarity(x, y, channel_axis=-1, data_range=255) for x, y in zip(a, b)]
    np.testing.assert_allclose(ours, ref, atol=1e-6)
    assert ssim(a, a) == pytest.approx(np.ones(3))
    ref_p = [metrics.peak_signal_noise_ratio(x, y, data_range=255) for x, y in zip(a, b)]
    np.testing.assert_allclose(psnr(a, b), ref_p, rtol=1e-9)
    assert np.all(psnr(a, a) == pytest.approx(100.0))


def test_r2_per_dim_scores_each_dim_and_skips_constant_ones():
    rng = np.random.default_rng(0)
    y = np.stack([rng.normal(size=200), rng.normal(size=200), np.full(200, 3.0)], axis=1)
    pred = np.stack([y[:, 0], np.zeros(200), np.full(200, 3.0)], axis=1)
    per_dim = r2_per_dim(y, pred)
    assert per_dim[0] == pytest.approx(1.0) and per_dim[1] < 0.0 and np.isnan(per_dim[2])
    assert r2_score(y, pred) == pytest.approx(np.nanmean(per_dim))
    with pytest.raises(ValueError, match="one shape"):
        r2_per_dim(y, pred[:, :2])
