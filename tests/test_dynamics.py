"""Learned dynamics models against independent truth: the particle's exact matrices, ridge as least
squares on augmented data, scikit-learn's GP posterior, the marginal-likelihood optimum, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from skills.dynamics import GPModel, LinearGaussianModel, LocallyWeightedModel, TransitionBuffer
from worlds.particle import DT, MAX_FORCE, MAX_SPEED, SUBSTEPS, ParticleEnv

H = DT * SUBSTEPS                                                   # one environment step, 0.05 s
# Five Euler substeps without clipping: v' = v + 5·dt·F, p' = p + 5·dt·v + dt²·(1+2+3+4+5)·F.
A_TRUE = np.block([[np.eye(2), H * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
B_TRUE = np.vstack([15 * DT ** 2 * np.eye(2), H * np.eye(2)])


def random_episode(seed: int = 0) -> TransitionBuffer:
    """One 200-step episode of independent uniform forces in the action box ±2.

    Independent forces excite both force directions every step, and the velocity they drive
    wanders (a random walk), so states, forces and the constant are linearly independent regressors;
    the forces are inside the box and the speed stays under the limit, so no clipping acts.
    """
    env, rng = ParticleEnv(), np.random.default_rng(seed)
    buf = TransitionBuffer(4, 2, capacity=16)
    s, _ = env.reset(seed=seed)
    for _ in range(200):
        a = rng.uniform(-MAX_FORCE, MAX_FORCE, 2)
        s2, *_ = env.step(a)
        buf.add(s, a, s2)
        s = s2
    assert np.abs(buf.arrays()[2][:, 2:]).max() < MAX_SPEED
    return buf


def test_least_squares_recovers_the_particle_dynamics_from_one_episode():
    buf = random_episode()
    assert len(buf) == 200
    model = LinearGaussianModel().fit(*buf.arrays())
    assert np.max(np.abs(model.A - A_TRUE)) < 1e-6 and np.max(np.abs(model.B - B_TRUE)) < 1e-6
    assert np.max(np.abs(model.c)) < 1e-6 and np.max(np.abs(model.cov)) < 1e-12
    S, U, S2 = buf.arrays()
    mean, var = model.predict(S, U)
    assert np.allclose(mean, S2, atol=1e-9) and var.shape == S.shape


def test_ridge_is_least_squares_on_augmented_rows_and_leaves_the_intercept_unshrunk():
    rng = np.random.default_rng(1)
    S, U = rng.normal(size=(30, 3)), rng.normal(size=(30, 2))
    S2 = S @ rng.normal(size=(3, 3)) + U @ rng.normal(size=(2, 3)) + 4.0 + 0.1 * rng.normal(size=(30, 3))
    lam = 2.5
    model = LinearGaussianModel(lam).fit(S, U, S2)
    Z = np.hstack([S, U, np.ones((30, 1))])
    Z_aug = np.vstack([Z, np.hstack([np.sqrt(lam) * np.eye(5), np.zeros((5, 1))])])
    theta = np.linalg.lstsq(Z_aug, np.vstack([S2, np.zeros((5, 3))]), rcond=None)[0]
    assert np.allclose(model.A, theta[:3].T) and np.allclose(model.B, theta[3:5].T) and np.allclose(model.c, theta[5])
    huge = LinearGaussianModel(1e12).fit(S, U, S2)
    assert np.max(np.abs(huge.A)) < 1e-9 and np.allclose(huge.c, S2.mean(axis=0))


def test_residual_covariance_estimates_the_noise_covariance():
    rng = np.random.default_rng(2)
    L = np.array([[0.2, 0.0], [0.1, 0.05]])
    S, U = rng.normal(size=(20000, 2)), rng.normal(size=(20000, 1))
    S2 = S @ np.array([[0.9, 0.1], [0.0, 0.8]]).T + U @ np.array([[0.0, 1.0]]) + rng.normal(size=(20000, 2)) @ L.T
    model = LinearGaussianModel().fit(S, U, S2)
    assert np.allclose(model.cov, L @ L.T, rtol=0.05, atol=5e-4)
    assert np.allclose(model.predict(S[:3], U[:3])[1], np.diag(model.cov))


def nonlinear_data(n: int = 150, seed: int = 3):
    rng = np.random.default_rng(seed)
    S, U = rng.uniform(-2, 2, (n, 2)), rng.uniform(-1, 1, (n, 1))
    S2 = np.stack([np.sin(S[:, 0]) + U[:, 0], S[:, 0] * S[:, 1]], 1)
    return S, U, S2


def test_very_wide_locally_weighted_regression_is_global_linear_regression():
    S, U, S2 = nonlinear_data()
    Sq, Uq, _ = nonlinear_data(20, seed=4)
    glob = LinearGaussianModel(0.1).fit(S, U, S2)
    lwr = LocallyWeightedModel(bandwidth=1e7, lam=0.1).fit(S, U, S2)
    mean_g, var_g = glob.predict(Sq, Uq)
    mean_l, var_l = lwr.predict(Sq, Uq)
    assert np.max(np.abs(mean_l - mean_g)) < 1e-8 and np.max(np.abs(var_l - var_g)) < 1e-8
    narrow = LocallyWeightedModel(bandwidth=[0.3, 0.3, 0.3]).fit(S, U, S2)
    _, _, truth = nonlinear_data(20, seed=4)
    assert np.abs(narrow.predict(Sq, Uq)[0] - truth).mean() < 0.25 * np.abs(mean_g - truth).mean()


def test_locally_weighted_regression_is_exact_on_linear_data_for_any_bandwidth():
    rng = np.random.default_rng(5)
    S, U = rng.normal(size=(40, 2)), rng.normal(size=(40, 1))
    S2 = S @ np.array([[1.0, 0.2], [0.3, 0.5]]).T + 2 * U - 1.0
    for h in (0.5, 3.0, [0.5, 1.0, 2.0]):
        mean, var = LocallyWeightedModel(h).fit(S, U, S2).predict(S[:5] + 0.1, U[:5])
        assert np.allclose(mean, (S[:5] + 0.1) @ np.array([[1.0, 0.2], [0.3, 0.5]]).T + 2 * U[:5] - 1.0, atol=1e-9)
        assert np.max(var) < 1e-18


def gp_data(n: int = 25, seed: int = 6, noise: float = 0.0):
    rng = np.random.default_rng(seed)
    S, U = rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 1))
    f = np.stack([np.sin(3 * S[:, 0]) + U[:, 0], np.cos(2 * S[:, 1]) * U[:, 0]], 1)
    return S, U, S + 0.1 * f + noise * rng.normal(size=(n, 2))


def test_gp_interpolates_its_training_points_and_is_uncertain_away_from_them():
    S, U, S2 = gp_data()
    gp = GPModel(noise=1e-8).fit(S, U, S2)
    mean, var = gp.predict(S, U)
    assert np.max(np.abs(mean - S2)) < 1e-4 and np.max(var) < 1e-6
    direction = np.array([1.0, 0.5, -0.5]) / np.linalg.norm([1.0, 0.5, -0.5])
    far = np.array([np.concatenate([S[0], U[0]]) + r * direction for r in (0.0, 0.5, 1.5, 4.0, 40.0)])
    _, v = gp.predict(far[:, :2], far[:, 2:])
    assert np.all(np.diff(v[2:], axis=0) > 0)                          # grows once away from the data
    signal = np.array([h["signal_var"] for h in gp.hyperparameters()]) * (S2 - S).std(axis=0) ** 2
    assert np.allclose(v[-1], signal, rtol=1e-6)                       # the prior variance, far away


def sklearn_gp(X, y, hyper):
    kernel = ConstantKernel(hyper["signal_var"], "fixed") * RBF(hyper["lengthscales"], "fixed") + \
        WhiteKernel(hyper["noise_var"], "fixed")
    return GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None, normalize_y=True).fit(X, y)


def test_gp_posterior_equals_scikit_learn_with_the_same_hyperparameters():
    S, U, S2 = gp_data()
    gp = GPModel().fit(S, U, S2)
    Sq, Uq, _ = gp_data(10, seed=7)
    mean, var = gp.predict(Sq, Uq)
    X, Xq = np.hstack([S, U]), np.hstack([Sq, Uq])
    for k, hyper in enumerate(gp.hyperparameters()):
        ref = sklearn_gp(X, S2[:, k] - S[:, k], hyper)
        m_ref, sd_ref = ref.predict(Xq, return_std=True)
        std_y = (S2[:, k] - S[:, k]).std()
        assert np.allclose(mean[:, k], Sq[:, k] + m_ref, atol=1e-6)
        assert np.allclose(var[:, k] + hyper["noise_var"] * std_y ** 2, sd_ref ** 2, rtol=1e-5, atol=1e-9)


def test_gp_hyperparameters_maximise_the_marginal_likelihood():
    S, U, S2 = gp_data(40, noise=0.01)
    gp = GPModel().fit(S, U, S2)
    X = np.hstack([S, U])
    for k, hyper in enumerate(gp.hyperparameters()):
        ref = sklearn_gp(X, S2[:, k] - S[:, k], hyper)
        unfixed = ConstantKernel(1.0) * RBF(np.ones(3)) + WhiteKernel(1.0)
        probe = GaussianProcessRegressor(unfixed, alpha=1e-10, optimizer=None, normalize_y=True).fit(
            X, S2[:, k] - S[:, k])
        theta = np.log(np.concatenate([[hyper["signal_var"]], hyper["lengthscales"], [hyper["noise_var"]]]))
        best = probe.log_marginal_likelihood(theta)
        assert best == pytest.approx(ref.log_marginal_likelihood_value_, rel=1e-9)
        for j in range(theta.size):
            for step in (-0.05, 0.05):
                assert probe.log_marginal_likelihood(theta + step * np.eye(theta.size)[j]) <= best + 1e-6


def test_transition_buffer_grows_and_returns_what_was_added():
    rng = np.random.default_rng(8)
    S, U, S2 = rng.normal(size=(37, 3)), rng.normal(size=(37, 1)), rng.normal(size=(37, 3))
    buf = TransitionBuffer(3, 1, capacity=4)
    for i in range(5):
        buf.add(S[i], U[i], S2[i])
    buf.extend(S[5:], U[5:], S2[5:])
    assert len(buf) == 37
    for got, want in zip(buf.arrays(), (S, U, S2)):
        assert np.array_equal(got, want)


def test_bad_input_raises_naming_the_parameter():
    S, U, S2 = np.zeros((10, 2)), np.zeros((10, 1)), np.zeros((10, 2))
    with pytest.raises(ValueError, match=r"next_states must have shape \(N, 2\)"):
        LinearGaussianModel().fit(S, U, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="same number of rows"):
        LinearGaussianModel().fit(S, U[:5], S2)
    with pytest.raises(ValueError, match="states must be finite"):
        LinearGaussianModel().fit(np.full((10, 2), np.nan), U, S2)
    with pytest.raises(TypeError, match="actions must be an array of real numbers"):
        LinearGaussianModel().fit(S, np.full((10, 1), "a"), S2)
    with pytest.raises(ValueError, match="needs at least 4 transitions, got 3"):
        LinearGaussianModel().fit(S[:3], U[:3], S2[:3])
    with pytest.raises(ValueError, match="rank-deficient"):
        LinearGaussianModel().fit(S, U, S2)                           # nothing excited
    with pytest.raises(ValueError, match="lam = -1.0: must be a finite real number ≥ 0"):
        LinearGaussianModel(-1.0)
    with pytest.raises(ValueError, match="bandwidth must be a positive"):
        LocallyWeightedModel(0.0)
    with pytest.raises(ValueError, match="bandwidth must have one value per input dimension"):
        LocallyWeightedModel([1.0, 1.0]).fit(S, U, S2)
    with pytest.raises(ValueError, match="noise = 0.0: must be a finite real number > 0"):
        GPModel(noise=0.0)
    with pytest.raises(ValueError, match="min_noise = -0.001: must be a finite real number ≥ 0"):
        GPModel(min_noise=-1e-3)
    with pytest.raises(ValueError, match="GPModel needs at least 2 transitions"):
        GPModel().fit(S[:1], U[:1], S2[:1])
    with pytest.raises(RuntimeError, match="predict before fit"):
        GPModel().predict(S, U)
    model = LinearGaussianModel().fit(*random_episode().arrays())
    with pytest.raises(ValueError, match=r"actions must have shape \(N, 2\)"):
        model.predict(np.zeros((3, 4)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"TransitionBuffer: state_dim = 0: must be an integer in \[1, 4096\]"):
        TransitionBuffer(0, 1)
    with pytest.raises(ValueError, match="transitions must have state size 3"):
        TransitionBuffer(3, 1).add(np.zeros(2), np.zeros(1), np.zeros(2))
