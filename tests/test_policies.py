"""Policies: formulas by hand, batch = single, params round trip, save → load → identical actions, bad input."""

import math

import numpy as np
import pytest
import torch

from options.core.checkpoint import CheckpointError
from skills.policies import (GaussianPolicy, LinearPolicy, MLPPolicy, PeriodicFeatures, SoftmaxPolicy,
                             StableLinearPolicy, particle_structured, particle_unstructured)

RNG = np.random.default_rng(0)


def test_stable_linear_policy_by_hand():
    theta = np.array([0.1, -0.2, 0.3, 0.0, 1.5, -0.5])
    s = np.array([0.2, 0.4, -1.0, 0.5])
    A = np.exp(theta[:4])
    v = A * (np.array([1.5, -0.5, 0.0, 0.0]) - s)
    expected = 10 * v[:2] + 10 * v[2:]
    pol = particle_structured()
    pol.set_params(theta)
    assert np.allclose(pol.act(s), expected, rtol=0, atol=1e-13)


def test_tied_linear_policy_by_hand():
    pol = particle_unstructured()
    theta = np.array([1.0, 2.0, -1.0, 0.5, 0.1, -0.3])
    pol.set_params(theta)
    s = np.array([0.2, 0.4, -1.0, 0.5])
    scalar = 1.0 * 0.2 + 2.0 * 0.4 - 1.0 * -1.0 + 0.5 * 0.5
    assert np.allclose(pol.act(s), [scalar + 0.1, scalar - 0.3])
    full = LinearPolicy(3, 2, params=np.arange(8.0))
    assert np.allclose(full.act([1.0, 0.0, 2.0]), [0 + 2 * 2 + 6, 3 + 5 * 2 + 7])


@pytest.mark.parametrize("pol", [particle_structured(), particle_unstructured(), LinearPolicy(4, 2)])
def test_batch_act_equals_act(pol):
    thetas = RNG.standard_normal((7, pol.n_params))
    states = RNG.standard_normal((7, 4))
    batch = pol.batch_act(thetas, states)
    for i in range(7):
        pol.set_params(thetas[i])
        assert np.array_equal(pol.act(states[i]), batch[i])


def test_periodic_features_by_hand():
    f = PeriodicFeatures()
    th, om = 0.7, -2.0
    x = f(torch.tensor([th, om])).numpy()
    args = [k * th + l * math.pi * om / 6.0 for k in (0, 1, 2) for l in (0, 1, 2)]
    assert np.allclose(x, np.r_[np.cos(args), np.sin(args)]) and f.dim == 18
    assert np.allclose(f(torch.tensor([math.cos(th), math.sin(th), om])).numpy(), x)


def test_softmax_policy_logits_are_one_feature_block_per_control():
    pol = SoftmaxPolicy(seed=0)
    assert pol.n_params == 3 * 18
    theta = RNG.standard_normal(54)
    pol.set_params(theta)
    obs = torch.tensor([[0.3, 1.0]], dtype=torch.float64)
    psi = PeriodicFeatures()(obs)[0].numpy()
    logits = pol.logits(obs)[0].detach().numpy()
    assert np.allclose(logits, theta.reshape(3, 18) @ psi, atol=1e-9)   # Gaussian factor ≈ one-hot


ALL = [lambda: particle_structured(gain_scale=0.5, target_scale=2.0), lambda: particle_unstructured(),
       lambda: LinearPolicy(3, 2), lambda: SoftmaxPolicy(seed=1), lambda: MLPPolicy(4, 2, hidden=(8, 8), seed=1),
       lambda: GaussianPolicy(3, 2, hidden=(5,), seed=1)]


@pytest.mark.parametrize("make", ALL)
def test_params_round_trip_and_save_load_identical_actions(make, tmp_path):
    pol = make()
    theta = RNG.standard_normal(pol.n_params)
    pol.set_params(theta)
    assert np.array_equal(pol.get_params(), theta)
    assert pol.param_scale().shape == theta.shape
    path = pol.save(tmp_path / "p")
    other = type(pol).load(path)
    assert np.array_equal(other.get_params(), theta) and other.config() == pol.config()
    dim = {"stable_linear_policy": 4, "linear_policy": getattr(pol, "obs_dim", 0),
           "softmax_policy": 2}.get(pol.kind, getattr(pol, "obs_dim", 0))
    obs = RNG.standard_normal((10, dim))
    if hasattr(pol, "generator"):
        pol.seed_(3)
        other.seed_(3)
        assert [np.asarray(pol.act(o)).tolist() for o in obs] == [np.asarray(other.act(o)).tolist() for o in obs]
        assert [np.asarray(pol.act(o, deterministic=True)).tolist() for o in obs] == \
            [np.asarray(other.act(o, deterministic=True)).tolist() for o in obs]
    else:
        assert all(np.array_equal(pol.act(o), other.act(o)) for o in obs)


def test_stable_linear_scale_comes_from_the_skill():
    assert np.array_equal(particle_structured(0.5, 2.0).param_scale(), [0.5] * 4 + [2.0] * 2)


def test_bad_input():
    pol = particle_structured()
    with pytest.raises(ValueError, match="6 parameters"):
        pol.set_params(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        pol.set_params([0, 0, 0, np.nan, 0, 0])
    with pytest.raises(ValueError, match="observations of size 4"):
        pol.act(np.zeros(3))
    with pytest.raises(ValueError, match="activation"):
        MLPPolicy(2, 2, activation="gelu2")


def test_corrupted_or_mismatched_file(tmp_path):
    path = particle_structured().save(tmp_path / "s")
    with pytest.raises(CheckpointError, match="expected a 'linear_policy'"):
        LinearPolicy.load(path)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:40])
    with pytest.raises(CheckpointError):
        StableLinearPolicy.load(bad)
    mlp = MLPPolicy(4, 2, hidden=(8,)).save(tmp_path / "m")

    class Wider(MLPPolicy):  # reads the file into a network of another shape
        @classmethod
        def from_config(cls, config):
            return MLPPolicy(4, 2, hidden=(9,))

    with pytest.raises(CheckpointError, match="do not fit"):
        Wider.load(mlp)
