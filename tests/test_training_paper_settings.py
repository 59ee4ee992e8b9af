"""The authors' training details as options: initialiser, RMSProp warm-up, and configs from older runs."""

from __future__ import annotations

import json
import math

import pytest
import torch

from sketchrl.agents.modular import SymbolMLPs, init_bounds
from sketchrl.training.config import LEGACY, TrainConfig
from sketchrl.training.optim import LazyRMSprop


def test_rmsprop_warm_up_starts_the_average_at_initial():
    p = torch.nn.Parameter(torch.tensor([1.0, -2.0]))
    opt = LazyRMSprop([p], lr=0.1, alpha=0.9, eps=1e-5, initial=1.0)
    g = torch.tensor([0.5, 0.001])
    p.grad = g.clone()
    opt.step()
    v = 0.9 * 1.0 + 0.1 * g**2
    expected = torch.tensor([1.0, -2.0]) - 0.1 * g / (v.sqrt() + 1e-5)
    torch.testing.assert_close(p.detach(), expected)
    # a tiny gradient moves its weight by ~lr * g (not lr, as with an average starting at 0)
    assert abs(float(p.detach()[1]) + 2.0) == pytest.approx(0.1 * 0.001 / math.sqrt(0.9), rel=1e-3)


@pytest.mark.parametrize("fused", [True, False])
def test_rmsprop_tensorflow_epsilon_goes_under_the_root(fused):
    """TensorFlow's ``lr g / sqrt(v + 1e-10)``: after an update with no gradient a row's average has
    decayed towards 0, and a gradient of 1e-6 then moves it by ~lr / sqrt(0.1 + 1e-10 / g^2) (0.30 lr),
    where 1e-5 added to the root gives 0.24 lr."""
    w = torch.nn.Parameter(torch.zeros(2, 1))
    opt = LazyRMSprop([w], lr=0.1, alpha=0.9, eps=0.0, eps_root=1e-10, initial=0.0, fused=fused)
    g = torch.tensor([[1e-6], [0.0]])
    w.grad = g.clone()
    opt.step()
    v = 0.1 * g**2
    torch.testing.assert_close(w.detach(), -0.1 * g / (v + 1e-10).sqrt(), rtol=1e-5, atol=0)
    assert float(w.detach()[0]) == pytest.approx(-0.1 * 1e-6 / math.sqrt(0.1e-12 + 1e-10), rel=1e-4)
    assert float(w.detach()[1]) == 0.0  # a zero gradient under a zero average: no 0 / 0
    with pytest.raises(ValueError, match="not both 0"):
        LazyRMSprop([torch.nn.Parameter(torch.zeros(2))], eps=0.0, eps_root=0.0)


def test_rmsprop_rejects_a_negative_initial_average():
    with pytest.raises(ValueError, match="initial"):
        LazyRMSprop([torch.nn.Parameter(torch.zeros(2))], initial=-1.0)


@pytest.mark.parametrize("init", ["torch", "unit-scaling"])
def test_subpolicy_initialisers_have_their_bounds(init):
    f, h, a = 12, 128, 6
    mlps = SymbolMLPs(3, f, h, a, -3.0, torch.Generator().manual_seed(0), init)
    b1, b2, bias_scale = init_bounds(init, f, h)
    if init == "unit-scaling":
        assert b1 == pytest.approx(1.43 * math.sqrt(3 / f)) and b2 == pytest.approx(1.43 * math.sqrt(3 / h))
        assert torch.all(mlps.b1 == 0) and torch.all(mlps.b2[:, :-1] == 0)
    else:
        assert b1 == pytest.approx(1 / math.sqrt(f)) and bias_scale == 1.0
    for w, bound in ((mlps.w1.detach(), b1), (mlps.w2.detach(), b2)):
        assert float(w.abs().max()) <= bound
        assert float(w.abs().max()) > 0.9 * bound  # the whole range is used
    assert torch.all(mlps.b2[:, -1] == -3.0)


def test_unknown_initialiser_is_rejected():
    with pytest.raises(ValueError, match="init"):
        TrainConfig(init="xavier").validate()
    with pytest.raises(ValueError, match="init"):
        init_bounds("xavier", 3, 3)


def test_defaults_are_the_authors_settings():
    c = TrainConfig()
    assert (c.init, c.loss_scale, c.rmsprop_initial, c.rmsprop_eps) == ("unit-scaling", "mean", 1.0, 1e-5)
    assert (c.lr, c.rmsprop_alpha, c.entropy_coef, c.grad_clip, c.batch_transitions) == (1e-3, 0.9, 1e-3, 1.0, 2000)


def test_a_config_from_before_these_settings_keeps_its_old_meaning(tmp_path):
    old = TrainConfig().to_dict()
    for key in ("init", "loss_scale", "rmsprop_initial"):
        del old[key]
    old["rmsprop_eps"] = 1e-8
    path = tmp_path / "config.json"
    path.write_text(json.dumps(old))
    loaded = TrainConfig.load(path)
    assert (loaded.init, loaded.loss_scale, loaded.rmsprop_initial) == ("torch", "sum", 0.0)
    assert set(LEGACY) <= set(TrainConfig().to_dict())
    # a config that names them keeps its own values
    path.write_text(json.dumps(TrainConfig().to_dict()))
    assert TrainConfig.load(path) == TrainConfig()
