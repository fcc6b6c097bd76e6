"""ModelConfig: field docs for --help, validation naming the field, profiles."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from tcwm_gym.config import add_config_args, config_from_args, field_docs
from tcwm_gym.world_model.config import PROFILES, ModelConfig, get_profile


def test_every_field_documented_and_cli_roundtrip():
    docs = field_docs(ModelConfig)
    names = [f.name for f in dataclasses.fields(ModelConfig)]
    assert set(docs) == set(names) and all(docs[n] for n in names)
    parser = argparse.ArgumentParser()
    add_config_args(parser, ModelConfig)
    args = parser.parse_args(["--method", "dinowm", "--d-s", "8", "--no-use-rec", "--pred-dim", "32"])
    cfg = config_from_args(ModelConfig, args)
    assert (cfg.method, cfg.d_s, cfg.use_rec, cfg.pred_dim) == ("dinowm", 8, False, 32)


@pytest.mark.parametrize("changes, field", [
    ({"d_s": 65}, "d_s"),
    ({"d_z": 0}, "d_z"),
    ({"num_hist": 2.5}, "num_hist"),
    ({"tau": 0.0}, "tau"),
    ({"dropout": 1.0}, "dropout"),
    ({"method": "dreamer"}, "method"),
    ({"projector": "vae"}, "projector"),
    ({"pred_dim": 30, "pred_heads": 4}, "pred_dim"),
    ({"lambda_rec": -1.0}, "lambda_rec"),
    ({"method": "muzero", "projector": "random"}, "projector"),
])
def test_validation_names_field(changes, field):
    with pytest.raises(ValueError, match=field):
        ModelConfig(**changes)


def test_profiles_and_active_terms():
    assert PROFILES["cpu"] == ModelConfig()
    paper = get_profile("paper")
    assert (paper.d_z, paper.d_s, paper.pred_depth, paper.pred_heads, paper.pred_mlp_dim) == (256, 64, 6, 16, 2048)
    assert (paper.tau, paper.proprio_emb_dim, paper.action_emb_dim, paper.projector) == (0.01, 64, 32, "linear")
    assert get_profile("paper", d_s=32).d_s == 32
    with pytest.raises(ValueError, match="profile"):
        get_profile("gpu")
    assert ModelConfig().active_terms == ("z_dyn", "s_dyn", "align", "rec")
    assert ModelConfig(use_align=False, use_rec=False).active_terms == ("z_dyn", "s_dyn")
    assert ModelConfig(method="dinowm").active_terms == ("z_dyn",)
    assert ModelConfig(method="muzero").active_terms == ("z_dyn", "bc")
