"""DDPM schedule algebra, the reverse chain, and the two eps-networks learning toy problems."""

from __future__ import annotations

import pytest
import torch

from agents.diffusion import DDPMSchedule, InverseDynamics, LatentPlanner, timestep_embedding


@pytest.mark.parametrize("kind", ["cosine", "linear"])
def test_schedule_is_monotone_and_q_sample_round_trips(kind):
    s = DDPMSchedule(50, kind)
    ab = s.alphas_cumprod
    assert ab.shape == (50,) and bool((ab[1:] < ab[:-1]).all())
    assert 0 < float(ab[-1]) < 0.05 and float(ab[0]) <= 1.0  # x_T is (almost) pure noise
    assert bool(((s.betas > 0) & (s.betas < 1)).all())
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(50, 3, 4, generator=g)
    noise = torch.randn(50, 3, 4, generator=g)
    t = torch.arange(50)
    xt = s.q_sample(x0, t, noise)
    torch.testing.assert_close(s.predict_x0(xt, t, noise), x0, atol=2e-4, rtol=1e-4)
    torch.testing.assert_close(s.q_sample(x0, 0, noise)[0], ab[0].sqrt() * x0[0] + (1 - ab[0]).sqrt() * noise[0])


def test_ancestral_step_with_the_true_noise_follows_the_forward_marginals():
    """With an oracle eps, x_{t-1} ~ q(x_{t-1} | x0) = N(sqrt(ab_{t-1}) x0, 1 - ab_{t-1})."""
    s = DDPMSchedule(50)
    g = torch.Generator().manual_seed(1)
    x0 = torch.full((40000, 1), 0.7)
    for t in (1, 20, 45):
        noise = torch.randn(x0.shape, generator=g)
        x_prev = s.step(s.q_sample(x0, t, noise), t, noise, generator=g)
        ab_prev = float(s.alphas_cumprod[t - 1])
        assert float(x_prev.mean()) == pytest.approx(ab_prev ** 0.5 * 0.7, abs=0.02)
        assert float(x_prev.var()) == pytest.approx(1 - ab_prev, rel=0.05, abs=2e-3)
    noise = torch.randn(x0.shape, generator=g)
    torch.testing.assert_close(s.step(s.q_sample(x0, 0, noise), 0, noise), x0)  # the last step adds no noise


def test_full_reverse_chain_from_noise_is_finite_and_seeded():
    s = DDPMSchedule(30)
    net = LatentPlanner(latent_dim=4, horizon=3, goal_conditioned=True, hidden=32, depth=2)
    zn, zg = torch.randn(2, 4), torch.randn(2, 4)
    calls = []

    def eps(x, t):
        calls.append(int(t[0]))
        return net(x, t, zn, zg)

    out = s.sample(eps, (2, 3, 4), generator=torch.Generator().manual_seed(0))
    again = s.sample(lambda x, t: net(x, t, zn, zg), (2, 3, 4), generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 3, 4) and torch.isfinite(out).all()
    assert calls == list(range(29, -1, -1))
    torch.testing.assert_close(out, again)
    clipped = s.sample(lambda x, t: torch.zeros_like(x), (5, 2), generator=torch.Generator().manual_seed(0), clip=1.0)
    assert float(clipped.abs().max()) <= 1.0  # eps = 0: x0 = x_t / sqrt(ab), clipped at every step


def test_timestep_embedding_and_bad_settings():
    e = timestep_embedding(torch.tensor([0, 1, 49]), 7)
    assert e.shape == (3, 7) and not torch.allclose(e[1], e[2])
    with pytest.raises(ValueError, match="schedule"):
        DDPMSchedule(10, "quadratic")
    with pytest.raises(ValueError, match="z_goal"):
        LatentPlanner(4, 3, goal_conditioned=True, hidden=8, depth=1)(torch.zeros(1, 3, 4), torch.zeros(1).long(),
                                                                     torch.zeros(1, 4))


def _fit(loss_fn, params, steps, lr=2e-3):
    opt = torch.optim.AdamW(params, lr=lr)
    for _ in range(steps):
        loss = loss_fn()
        opt.zero_grad()
        loss.backward()
        opt.step()


def test_idm_recovers_the_actions_of_a_linear_system():
    """z' = A z + B a with B of full column rank: a is a function of (z, z'), the IDM must find it."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    d, da = 6, 2
    A = torch.eye(d) + 0.3 * torch.randn(d, d, generator=g)
    B = torch.randn(d, da, generator=g)

    def batch(n):
        z, a = torch.randn(n, d), torch.rand(n, da) * 2 - 1
        return z, z @ A.T + a @ B.T, a

    s = DDPMSchedule(20)
    idm = InverseDynamics(d, da, hidden=96, depth=2)

    def loss():
        z, zn, a = batch(128)
        noise, t = torch.randn_like(a), s.sample_timesteps(128)
        return ((idm(s.q_sample(a, t, noise), t, z, zn) - noise) ** 2).mean()

    _fit(loss, idm.parameters(), 300)
    z, zn, a = batch(400)
    with torch.no_grad():
        a_hat = s.sample(lambda x, t: idm(x, t, z, zn), (400, da), generator=torch.Generator().manual_seed(1), clip=1.0)
    r2 = 1 - ((a_hat - a) ** 2).sum(0) / ((a - a.mean(0)) ** 2).sum(0)
    assert float(r2.min()) > 0.9, r2
    assert float((a_hat - a).abs().mean()) < 0.1


def test_latent_planner_learns_toy_trajectories():
    """Trajectories z_{k+1} = 0.8 z_k toward the goal 0: the planner's held-out loss must fall."""
    torch.manual_seed(0)
    d, hp = 4, 5
    s = DDPMSchedule(20)
    net = LatentPlanner(d, hp, goal_conditioned=True, hidden=64, depth=2)
    decay = 0.8 ** torch.arange(1, hp + 1, dtype=torch.float32)

    def batch(n):
        z = torch.randn(n, d)
        return z, z[:, None] * decay[None, :, None], torch.zeros(n, d)

    gen = torch.Generator().manual_seed(3)
    ze, xe, ge = batch(512)
    ne, te = torch.randn(xe.shape, generator=gen), torch.randint(0, 20, (512,), generator=gen)

    def held_out():
        with torch.no_grad():
            return float(((net(s.q_sample(xe, te, ne), te, ze, ge) - ne) ** 2).mean())

    before = held_out()

    def loss():
        z, x, goal = batch(128)
        noise, t = torch.randn_like(x), s.sample_timesteps(128)
        return ((net(s.q_sample(x, t, noise), t, z, goal) - noise) ** 2).mean()

    _fit(loss, net.parameters(), 250)
    after = held_out()
    assert after < 0.5 * before, (before, after)
    with torch.no_grad():
        plan = s.sample(lambda x, t: net(x, t, ze[:64], ge[:64]), (64, hp, d), generator=gen, clip=4.0)
    err = float((plan - xe[:64]).pow(2).mean())
    assert err < 0.25 * float(xe[:64].pow(2).mean())  # closer to the true trajectory than the zero guess
