"""agents.train_state: a training loop's state written, restored exactly, and refused when it is not its own."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.train_state import load_train_state, save_train_state


def _loop():
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0 / (1 + s))
    return net, opt, sched, np.random.default_rng(0)


def _steps(net, opt, sched, gen, n):
    out = []
    for _ in range(n):
        x = torch.randn(4, 3) + float(gen.normal())
        loss = net(x).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        out.append(float(loss.detach()))
    return out


def test_a_restored_state_continues_as_the_uninterrupted_run(tmp_path):
    net, opt, sched, gen = _loop()
    whole = _steps(net, opt, sched, gen, 6)
    net2, opt2, sched2, gen2 = _loop()
    first = _steps(net2, opt2, sched2, gen2, 3)
    key = {"lr": 1e-2}
    save_train_state(tmp_path / "s.pt", {"net": net2}, opt2, sched2, 3, {"loss": first}, gen2, key, 1.5)
    net3, opt3, sched3, gen3 = _loop()
    _steps(net3, opt3, sched3, np.random.default_rng(9), 1)  # another state, overwritten by the restore
    got = load_train_state(tmp_path / "s.pt", {"net": net3}, opt3, sched3, gen3, key)
    assert got == {"step": 3, "hist": {"loss": first}, "elapsed_s": 1.5}
    assert first + _steps(net3, opt3, sched3, gen3, 3) == pytest.approx(whole, rel=0, abs=0)
    torch.testing.assert_close(net3.weight, net.weight, rtol=0, atol=0)


def test_missing_foreign_and_corrupt_states(tmp_path, caplog):
    net, opt, sched, gen = _loop()
    assert load_train_state(tmp_path / "none.pt", {"net": net}, opt, sched, gen, {}) is None
    save_train_state(tmp_path / "s.pt", {"net": net}, opt, sched, 1, {}, gen, {"lr": 1}, 0.0)
    assert load_train_state(tmp_path / "s.pt", {"net": net}, opt, sched, gen, {"lr": 2}) is None
    assert "other settings" in caplog.text
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="corrupt or truncated.*delete it"):
        load_train_state(tmp_path / "bad.pt", {"net": net}, opt, sched, gen, {})
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not one this loop wrote"):
        load_train_state(tmp_path / "other.pt", {"net": net}, opt, sched, gen, {})
