"""WorldModel: loss terms, gradient routing, switches, baselines, rollout, z^s selection, overfitting."""

from __future__ import annotations

import math

import pytest
import torch

from tcwm_gym.world_model.config import ModelConfig
from tcwm_gym.world_model.model import WorldModel

D, N, P, A, FS = 24, 4, 5, 2, 2
SMALL = dict(d_z=16, d_s=4, proprio_emb_dim=4, action_emb_dim=4, pred_depth=2, pred_heads=2,
             pred_mlp_dim=32, frameskip=FS)


def make(seed: int = 0, **kw) -> WorldModel:
    torch.manual_seed(seed)
    return WorldModel(ModelConfig(**{**SMALL, **kw}), token_dim=D, num_tokens=N, proprio_dim=P, action_dim=A)


def make_batch(b: int = 6, t: int = 4, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"tokens": torch.randn(b, t, N, D, generator=g), "proprio": torch.randn(b, t, P, generator=g),
            "actions": torch.randn(b, t, A * FS, generator=g)}


def grad_modules(model: WorldModel, term: str, batch=None) -> set[str]:
    """Top-level submodules that receive a non-zero gradient from one loss term."""
    model.zero_grad(set_to_none=True)
    model.loss_terms(batch or make_batch())[term].backward()
    hit = set()
    for name, p in model.named_parameters():
        if p.grad is not None and float(p.grad.abs().sum()) > 0:
            hit.add(name.split(".")[0])
    return hit


@pytest.mark.parametrize("method", ["tcwm", "dinowm", "muzero"])
def test_terms_present_and_finite(method):
    model = make(method=method)
    total, terms = model.loss(make_batch())
    assert set(model.cfg.active_terms) <= set(terms) and "total" in terms
    assert all(math.isfinite(v) for v in terms.values())
    assert total.requires_grad and float(total.detach()) == pytest.approx(terms["total"])


def test_total_is_weighted_sum():
    model = make(lambda_align=0.3, lambda_rec=0.7, lambda_sdyn=2.0, l1_g=1e-2)
    _, t = model.loss(make_batch())
    # group (default): the penalty is logged, applied by the prox step, and not part of the loss.
    assert t["align"] == pytest.approx(t["align_nce"], rel=1e-5)
    assert t["l1_g"] == pytest.approx(1e-2 * float(model.align_heads.g.weight.detach().norm(dim=0).sum()), rel=1e-5)
    assert t["total"] == pytest.approx(t["z_dyn"] + 2.0 * t["s_dyn"] + 0.3 * t["align"] + 0.7 * t["rec"], rel=1e-5)
    l1 = make(zs_select="l1", l1_g=1e-2, lambda_align=0.3, lambda_rec=0.7, lambda_sdyn=2.0)
    _, t = l1.loss(make_batch())
    assert t["l1_g"] == pytest.approx(1e-2 * float(l1.align_heads.g.weight.detach().abs().sum()), rel=1e-5)
    assert t["align"] == pytest.approx(t["align_nce"] + t["l1_g"], rel=1e-5)
    assert t["total"] == pytest.approx(t["z_dyn"] + 2.0 * t["s_dyn"] + 0.3 * t["align"] + 0.7 * t["rec"], rel=1e-5)


def test_group_penalty_acts_by_the_prox_step_not_the_gradient():
    model = make(l1_g=10.0)
    w = model.align_heads.g.weight
    terms = model.loss_terms(make_batch())
    g_total = torch.autograd.grad(terms["total"], w, retain_graph=True)[0]
    g_nce = torch.autograd.grad(model.cfg.lambda_align * terms["align_nce"], w)[0]
    torch.testing.assert_close(g_total, g_nce)
    before = model.align_heads.g.weight.detach().norm(dim=0)
    model.sparsity_step(lr=1e-3)
    after = model.align_heads.g.weight.detach().norm(dim=0)
    shrunk = (before - 1e-3 * model.cfg.lambda_align * 10.0).clamp_min(0)
    torch.testing.assert_close(after, shrunk * float(before.norm() / shrunk.norm()))


def test_gradient_routing():
    model = make()
    rec = grad_modules(model, "rec")
    assert {"projector", "decoder", "proprio_embed"} <= rec
    assert not rec & {"predictor", "pred_out", "action_embed", "align_heads", "proprio_head"}
    align = grad_modules(model, "align")
    assert {"projector", "align_heads", "proprio_embed"} <= align
    assert not align & {"predictor", "pred_out", "decoder", "proprio_head"}
    sdyn = grad_modules(model, "s_dyn")
    assert {"predictor", "proprio_head", "projector", "action_embed"} <= sdyn
    assert not sdyn & {"decoder", "align_heads", "pred_out"}
    zdyn = grad_modules(model, "z_dyn")
    assert {"predictor", "pred_out", "projector"} <= zdyn and not zdyn & {"decoder", "align_heads", "proprio_head"}


@pytest.mark.parametrize("switch, term, head", [
    ("use_rec", "rec", "decoder"), ("use_align", "align", "align_heads"), ("use_sdyn", "s_dyn", "proprio_head"),
])
def test_switch_off_removes_term_and_head(switch, term, head):
    model = make(**{switch: False})
    _, terms = model.loss(make_batch())
    assert term not in terms and getattr(model, head) is None
    assert model.num_parameters() < make().num_parameters()
    assert head not in grad_modules(model, "total")


@pytest.mark.parametrize("method, detach, expect_grad", [
    ("tcwm", False, True), ("tcwm", True, False), ("dinowm", False, False), ("muzero", False, False),
])
def test_target_stop_gradient(method, detach, expect_grad):
    # The last frame only enters z_dyn as the target, so its grad shows whether the target is detached.
    model = make(method=method, detach_target=detach)
    batch = make_batch()
    batch["proprio"].requires_grad_(True)
    model.loss_terms(batch)["z_dyn"].backward()
    last = batch["proprio"].grad[:, -1].abs().sum()
    assert (float(last) > 0) == expect_grad
    assert float(batch["proprio"].grad[:, 0].abs().sum()) > 0


def test_dinowm_latent_is_the_embedding():
    model = make(method="dinowm")
    assert model.projector is None and model.latent_dim == D + 4
    assert not any(n.startswith(("projector", "decoder", "align_heads", "proprio_head")) for n, _ in model.named_parameters())
    b = make_batch()
    z = model.encode(b["tokens"], b["proprio"])
    vis, prop = model.split_latent(z)
    assert torch.equal(vis, b["tokens"]) and prop.shape == (6, 4, N, 4)
    assert torch.equal(model.decode_embedding(z), b["tokens"])
    _, terms = model.loss(b)
    assert set(terms) == {"z_dyn", "z_visual", "z_proprio", "total"}
    # One MSE over all predicted channels, as DINO-WM's z_loss.
    assert terms["z_dyn"] == pytest.approx((D * terms["z_visual"] + 4 * terms["z_proprio"]) / (D + 4), rel=1e-5)
    with pytest.raises(ValueError, match="proprio head"):
        model.predict_proprio(z, b["actions"])
    with pytest.raises(ValueError, match="alignment"):
        model.task_dims()


def test_muzero_heads():
    model = make(method="muzero")
    assert model.decoder is None and model.align_heads is None and model.policy_head is not None
    bc = grad_modules(model, "bc")
    assert bc == {"policy_head", "projector", "proprio_embed"}


def test_random_projector_not_trained():
    model = make(projector="random")
    assert not any(p.requires_grad for p in model.projector.parameters())
    assert "projector.weight" in model.state_dict()
    assert make().num_parameters() - model.num_parameters() == (D + 4) * 16 + 16
    assert "projector" not in grad_modules(model, "total")


def test_rollout_shapes_and_consistency_with_predict():
    model = make().eval()
    b = 300
    z_hist = torch.randn(b, 3, N, 16)
    a_hist = torch.randn(b, 2, A * FS)
    actions = torch.randn(b, 5, A * FS)
    with torch.no_grad():
        out, prop = model.rollout(z_hist, actions, a_hist=a_hist, return_proprio=True)
        assert out.shape == (b, 5, N, 16) and prop.shape == (b, 5, P)
        first = model.predict(z_hist, torch.cat([a_hist, actions[:, :1]], 1))
        assert torch.allclose(out[:, 0], first, atol=1e-5)
        # Step 2 slides the window: [z1, z2, z3_hat] with actions [a1, a2, a3].
        win = torch.cat([z_hist[:, 1:], out[:, :1]], 1)
        second = model.predict(win, torch.cat([a_hist[:, 1:], actions[:, :2]], 1))
        assert torch.allclose(out[:, 1], second, atol=1e-5)
        full = model.predict_proprio(z_hist, torch.cat([a_hist, actions[:, :1]], 1))[:, -1]
        assert torch.allclose(prop[:, 0], full, atol=1e-5)
        # From a single frame: step k uses the first k+1 window positions.
        one = model.rollout(z_hist[:, :1], actions)
        assert torch.allclose(one[:, 0], model.predict(z_hist[:, :1], actions[:, :1]), atol=1e-5)
        assert torch.allclose(one[:, 1], model.predict(torch.stack([z_hist[:, 0], one[:, 0]], 1), actions[:, :2]), atol=1e-5)
    with pytest.raises(ValueError, match="a_hist"):
        model.rollout(z_hist, actions)
    with pytest.raises(ValueError, match="frameskip"):
        model.rollout(z_hist[:, :1], torch.randn(b, 5, A))


def test_task_dims_follow_g_columns():
    model = make()
    with torch.no_grad():
        model.align_heads.g.weight.zero_()
        model.align_heads.g.weight[:, [2, 5, 11]] = 1.0
        model.align_heads.g.weight[0, 7] = 0.05  # below 0.1 * max
    assert model.task_dims(0.1).tolist() == [2, 5, 11]
    assert model.task_mask(0.01).sum() == 4
    assert model.task_relevance().shape == (16,)


def test_batch_validation_and_action_length():
    model = make()
    b = make_batch()
    short = dict(b, actions=b["actions"][:, :3])
    assert model.loss(b)[1] == model.loss(short)[1]  # the last frame's action is not used
    with pytest.raises(ValueError, match="frameskip"):
        model.loss(dict(b, actions=b["actions"][..., :A]))
    with pytest.raises(ValueError, match="num_hist"):
        model.loss(make_batch(t=6))
    with pytest.raises(ValueError, match="lacks"):
        model.loss({"tokens": b["tokens"]})


def test_deterministic_and_pred_dim():
    m1, m2 = make(seed=3), make(seed=3)
    assert all(torch.equal(p, q) for p, q in zip(m1.state_dict().values(), m2.state_dict().values()))
    assert m1.loss(make_batch())[1] == m2.loss(make_batch())[1]
    wide = make(pred_dim=32)
    assert isinstance(wide.pred_in, torch.nn.Linear) and wide.predictor.dim == 32
    assert math.isfinite(wide.loss(make_batch())[1]["total"])
    assert make().build_kwargs == {"token_dim": D, "num_tokens": N, "proprio_dim": P, "action_dim": A}


def _linear_system(n: int, t: int, g: torch.Generator):
    """2-D point, s' = clip(s + 0.3 a); tokens = fixed random linear map of s per patch."""
    s = torch.rand(n, 2, generator=g) * 2 - 1
    acts = torch.rand(n, t, 2, generator=g) * 2 - 1
    states = [s]
    for k in range(t - 1):
        s = (s + 0.3 * acts[:, k]).clamp(-1, 1)
        states.append(s)
    return torch.stack(states, 1), acts


def test_overfits_linear_dynamical_system():
    g = torch.Generator().manual_seed(0)
    n_tok, d_tok = 4, 16
    mix = torch.randn(2, n_tok * d_tok, generator=g)
    cfg = dict(d_z=16, d_s=4, proprio_emb_dim=4, action_emb_dim=8, pred_depth=2, pred_heads=2,
               pred_mlp_dim=64, frameskip=1)
    torch.manual_seed(0)
    model = WorldModel(ModelConfig(**cfg), token_dim=d_tok, num_tokens=n_tok, proprio_dim=2, action_dim=2)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)

    def batch(n):
        states, acts = _linear_system(n, 4, g)
        return {"tokens": (states @ mix).reshape(n, 4, n_tok, d_tok), "proprio": states, "actions": acts}

    hist = []
    for _ in range(200):
        total, terms = model.loss(batch(32))
        opt.zero_grad()
        total.backward()
        opt.step()
        hist.append(terms["z_dyn"])
    first, last = sum(hist[:5]) / 5, sum(hist[-10:]) / 10
    assert last < first / 5, (first, last)
    # Not collapse: the held-out error is small relative to the spread of the targets.
    model.eval()
    with torch.no_grad():
        b = batch(256)
        z = model.encode(b["tokens"], b["proprio"])
        pred = model.predict_all(z[:, :-1], b["actions"][:, :-1])
        rel = float(((pred - z[:, 1:]) ** 2).mean() / z[:, 1:].var(dim=(0, 1)).mean())
    assert rel < 0.15, rel
