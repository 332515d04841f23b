"""SEDS (Khansari-Zadeh & Billard 2011): the Lyapunov decrease, the constraint, convergence, the fit, inputs, save/load."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from options.core import checkpoint
from options.option import Option
from skillworks.tasks.hallway.skills import demonstration
from skills.seds import SEDS

GOAL = np.array([6.5, 9.5])


def curved_demos():
    """Three L-shaped smoothed paths into ``GOAL`` (the shape of the hallway demonstrations)."""
    ts, Ys = [], []
    for start, corner in (((1.5, 11.5), (5.5, 11.0)), ((2.5, 7.5), (5.0, 8.5)), ((4.5, 11.5), (5.5, 10.0))):
        t, Y = demonstration(np.array([start, corner, GOAL]), 4.0, 0.1)
        ts.append(t)
        Ys.append(Y)
    return ts, Ys


@pytest.fixture(scope="module")
def fitted():
    ts, Ys = curved_demos()
    return SEDS(2, 3, margin=0.2, action_scale=2.0, speed_gain=2.0, seed=3).fit(ts, Ys, attractor=GOAL), ts, Ys


def box_and_far_states(Ys, n=1000, seed=0):
    """``n`` states in a box around the demonstrations, ``n`` far outside it (10 to 1e4 units away)."""
    rng = np.random.default_rng(seed)
    X = np.concatenate(Ys)
    lo, hi = X.min(0) - 1.0, X.max(0) + 1.0
    inside = rng.uniform(lo, hi, (n, 2))
    direction = rng.normal(size=(n, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    far = GOAL + direction * 10 ** rng.uniform(1, 4, (n, 1))
    return inside, far


# ------------------------------------------------------------------ stability
def test_lyapunov_derivative_is_negative_in_the_box_and_far_outside(fitted):
    seds, _, Ys = fitted
    for X in box_and_far_states(Ys):
        e = X - seds.attractor
        vdot = seds.lyapunov_derivative(X)
        assert np.all(vdot < 0)
        # the margin's bound V̇ ≤ −δ‖ξ − ξ*‖² holds too (the constraint A_k + A_kᵀ ≼ −2δI)
        assert np.all(vdot <= -seds.margin * np.sum(e * e, axis=1) * (1 - 1e-9))
        assert np.allclose(vdot, np.sum(e * seds.velocity(X), axis=1))
    assert np.array_equal(seds.velocity(GOAL[None]), np.zeros((1, 2)))
    assert seds.lyapunov_derivative(GOAL[None])[0] == 0.0


def test_every_eigenvalue_of_the_symmetric_parts_is_negative(fitted):
    seds = fitted[0]
    A = seds.matrices
    eig = np.linalg.eigvalsh(A + A.transpose(0, 2, 1))
    assert np.all(eig <= -2 * seds.margin * (1 - 1e-12))
    assert seds.contraction_rate() == pytest.approx(-eig.max() / 2)
    assert np.allclose(seds.offsets, -np.einsum("kij,j->ki", A, GOAL))


@settings(max_examples=60, deadline=None)
@given(d=st.integers(1, 3), k=st.integers(1, 4), margin=st.floats(1e-3, 2.0), seed=st.integers(0, 2**31 - 1))
def test_any_parameters_and_mixture_give_a_stable_field(d, k, margin, seed):
    rng = np.random.default_rng(seed)
    seds = SEDS(d, k, attractor=rng.normal(size=d), margin=margin)
    seds.set_params(rng.normal(scale=rng.uniform(0.1, 10), size=k * d * d))
    B = rng.normal(size=(k, d, d))
    seds.set_gmm(rng.dirichlet(np.ones(k)) * 0.98 + 0.02 / k, rng.normal(scale=3, size=(k, d)),
                 B @ B.transpose(0, 2, 1) + 0.1 * np.eye(d))
    A = seds.matrices
    assert np.all(np.linalg.eigvalsh(A + A.transpose(0, 2, 1)) <= -2 * margin * (1 - 1e-9))
    X = seds.attractor + rng.normal(size=(200, d)) * 10 ** rng.uniform(-3, 3, (200, 1))
    e = X - seds.attractor
    assert np.all(seds.lyapunov_derivative(X) <= -margin * np.sum(e * e, axis=1) * (1 - 1e-9))


def rk4(f, X, dt, steps):
    for _ in range(steps):
        k1 = f(X)
        k2 = f(X + 0.5 * dt * k1)
        k3 = f(X + 0.5 * dt * k2)
        k4 = f(X + dt * k3)
        X = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


def test_integrating_the_field_reaches_the_attractor_at_the_guaranteed_rate(fitted):
    seds, _, Ys = fitted
    r = seds.contraction_rate()
    T = np.log(1e4) / r                                   # ‖ξ(T) − ξ*‖ ≤ 1e-4‖ξ(0) − ξ*‖
    steps = int(np.ceil(T / 0.1))
    for X0 in box_and_far_states(Ys):
        XT = rk4(seds.velocity, X0, T / steps, steps)
        d0, dT = np.linalg.norm(X0 - GOAL, axis=1), np.linalg.norm(XT - GOAL, axis=1)
        assert np.all(dT <= 1.01e-4 * d0)


def test_the_saturated_command_reaches_the_attractor_from_the_box(fitted):
    seds, _, Ys = fitted
    X0 = box_and_far_states(Ys, n=300)[0]
    speed = seds.action_scale

    def command(X):
        return speed * seds.command(X)

    assert np.all(np.linalg.norm(command(X0), axis=1) <= speed * (1 + 1e-12))
    XT = rk4(command, X0, 0.05, 1200)                    # 60 s
    assert np.max(np.linalg.norm(XT - GOAL, axis=1)) < 1e-3


# ------------------------------------------------------------------ the fit
def linear_demos(A, target, starts, velocities=True):
    ts, Ys, Vs = [], [], []
    t = np.linspace(0.0, 6.0, 121)
    for p0 in starts:
        Y = np.array([target + expm(A * tk) @ (np.asarray(p0) - target) for tk in t])
        ts.append(t)
        Ys.append(Y)
        Vs.append((Y - target) @ A.T)
    return ts, Ys, (Vs if velocities else None)


STABLE = np.array([[-0.5, 1.0], [-1.0, -0.75]])          # symmetric part −diag(0.5, 0.75): inside the constraint
TARGET = np.array([1.0, -0.5])
STARTS = [(3.0, 1.0), (-2.0, 2.0), (0.0, -3.0), (4.0, -2.0)]


def test_one_component_recovers_a_stable_linear_system():
    ts, Ys, Vs = linear_demos(STABLE, TARGET, STARTS)
    seds = SEDS(2, 1, margin=0.05, ridge=0.0).fit(ts, Ys, Vs, attractor=TARGET)
    assert seds.fit_error < 1e-10
    assert np.allclose(seds.matrices[0], STABLE, atol=1e-5)


@pytest.mark.parametrize("exact_velocities", [True, False])
def test_the_fit_reproduces_the_demonstrations_of_a_stable_linear_system(exact_velocities):
    ts, Ys, Vs = linear_demos(STABLE, TARGET, STARTS, exact_velocities)
    default = SEDS(2, 3, margin=0.05, ridge=0.0, seed=1).fit(ts, Ys, Vs)
    assert np.allclose(default.attractor, np.mean([Y[-1] for Y in Ys], axis=0))   # attractor by default
    seds = SEDS(2, 3, margin=0.05, ridge=0.0, seed=1).fit(ts, Ys, Vs, attractor=TARGET)
    bound = 1e-4 if exact_velocities else 2e-2                    # finite-difference velocities: O(h²) error
    for t, Y in zip(ts, Ys):
        X = [Y[0][None]]
        for _ in range(len(t) - 1):
            X.append(rk4(seds.velocity, X[-1], (t[1] - t[0]) / 10, 10))
        err = np.linalg.norm(np.concatenate(X) - Y, axis=1).max() / np.linalg.norm(Y[0] - TARGET)
        assert err < bound, err


def test_the_ridge_sets_the_undetermined_directions_to_the_isotropic_rate():
    t = np.linspace(0.0, 5.0, 101)
    Y = np.stack([3.0 * np.exp(-t), np.zeros_like(t)], axis=1)        # ẋ = −x on the x-axis: A[:, 1] undetermined
    V = -Y
    seds = SEDS(2, 1, margin=0.05, ridge=1e-3).fit(t, Y, V, attractor=(0.0, 0.0))
    assert np.allclose(seds.matrices[0], -np.eye(2), atol=1e-6)           # λ₀ = 1: the best isotropic rate
    assert seds.fit_error < 1e-10
    stiff = SEDS(2, 1, margin=0.05, ridge=1e-3).fit(t, Y, V, attractor=(0.0, 0.0))
    stiff.set_params(stiff.get_params() * 3.0)
    assert stiff.loss_and_gradient(t, Y, V)[0] > seds.loss_and_gradient(t, Y, V)[0]


def test_a_system_outside_the_constraint_is_fitted_inside_it():
    shear = np.array([[-1.0, 4.0], [0.0, -1.0]])                  # eigenvalues −1, −1; A + Aᵀ indefinite
    assert np.linalg.eigvalsh(shear + shear.T).max() > 0
    ts, Ys, Vs = linear_demos(shear, TARGET, STARTS)
    seds = SEDS(2, 1, margin=0.05).fit(ts, Ys, Vs, attractor=TARGET)
    A = seds.matrices[0]
    assert np.linalg.eigvalsh(A + A.T).max() <= -0.1 * (1 - 1e-9)
    assert seds.fit_error > 1e-3                                  # it cannot reproduce them exactly


def test_the_objective_gradient_matches_finite_differences(fitted):
    seds, ts, Ys = fitted
    probe = SEDS.from_config(seds.config())
    probe.load_state_arrays(seds.state_arrays())
    theta = probe.get_params() + np.random.default_rng(0).normal(scale=0.3, size=probe.n_params)
    probe.set_params(theta)
    _, grad = probe.loss_and_gradient(ts, Ys)
    fd = np.zeros_like(theta)
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = 1e-6
        probe.set_params(theta + e)
        up = probe.loss_and_gradient(ts, Ys)[0]
        probe.set_params(theta - e)
        fd[i] = (up - probe.loss_and_gradient(ts, Ys)[0]) / 2e-6
    assert np.allclose(grad, fd, rtol=1e-5, atol=1e-7)


def test_the_fit_is_reproducible_from_its_seed():
    ts, Ys = curved_demos()
    a = SEDS(2, 3, seed=7).fit(ts, Ys)
    b = SEDS(2, 3, seed=7).fit(ts, Ys)
    assert np.array_equal(a.get_params(), b.get_params()) and np.array_equal(a.means, b.means)


# ------------------------------------------------------------------ as a skill
def test_act_is_the_saturated_field_in_the_world_action_convention(fitted):
    seds = fitted[0]
    near = GOAL + np.array([0.05, -0.02])
    f = seds.velocity(near[None])[0]
    assert np.allclose(seds.act(np.r_[near, 0.3, -0.1, 6.5, 9.5]), seds.speed_gain * f / seds.action_scale)
    far = np.array([1.5, 11.5])
    a = seds.act({"position": far, "velocity": (0.0, 0.0)})
    f = seds.velocity(far[None])[0]
    assert np.linalg.norm(a) == pytest.approx(1.0) and np.allclose(a, f / np.linalg.norm(f))
    option = Option.from_skill(seds, time_limit=5, name="to the hallway")
    assert np.allclose(option.policy(np.r_[far, 0.0, 0.0]), a)


def test_the_option_reaches_the_hallway_in_the_four_rooms(fitted):
    from options.execution import run_option
    from options.regions import at_hallway
    from worlds.four_rooms import FourRoomsEnv
    from worlds.layouts import FOUR_ROOMS

    seds = fitted[0]
    hit = at_hallway(FOUR_ROOMS, (3, 6))
    option = Option.from_skill(seds, termination=hit, time_limit=60)
    env = FourRoomsEnv(goal=(3, 6))
    for p in ((1.5, 11.5), (3.0, 8.0), (5.5, 7.5)):
        obs, _ = env.reset(seed=0, options={"position": p})
        result = run_option(env, obs, option, 1.0, np.random.default_rng(0))
        assert hit(result.next_obs)


def test_save_load_round_trip(fitted, tmp_path):
    seds = fitted[0]
    path = seds.save(tmp_path / "seds.npz")
    back = SEDS.load(path)
    assert back.config() == seds.config()
    assert np.array_equal(back.get_params(), seds.get_params())
    X = box_and_far_states(fitted[2], n=50)[0]
    assert np.array_equal(back.velocity(X), seds.velocity(X))
    with pytest.raises(checkpoint.CheckpointError, match="n_components"):
        SEDS.from_config({**seds.config(), "n_components": 2**20, "n_dims": 64})


# ------------------------------------------------------------------ bad input
def test_bad_demonstrations_raise_naming_the_parameter():
    ts, Ys = curved_demos()
    seds = SEDS(2, 3)
    with pytest.raises(ValueError, match="Ys must hold at least one demonstration"):
        seds.fit([], [])
    with pytest.raises(ValueError, match=r"ts holds 3 time arrays but Ys holds 2"):
        seds.fit(ts, Ys[:2])
    with pytest.raises(ValueError, match=r"Ys\[1\] must have shape \(41, 2\)"):
        seds.fit(ts, [Ys[0], Ys[1][:, :1], Ys[2]])
    bad = Ys[2].copy()
    bad[5, 0] = np.nan
    with pytest.raises(ValueError, match=r"Ys\[2\] must be finite"):
        seds.fit(ts, [Ys[0], Ys[1], bad])
    with pytest.raises(ValueError, match=r"ts\[0\] must be finite and strictly increasing"):
        seds.fit([ts[0][::-1], ts[1], ts[2]], Ys)
    with pytest.raises(ValueError, match=r"ts\[0\] must be 1-D with at least 3 samples"):
        seds.fit(ts[0][:2], Ys[0][:2])
    with pytest.raises(ValueError, match=r"velocities\[0\] must be finite with shape"):
        seds.fit(ts, Ys, velocities=[np.zeros((3, 2))] * 3)
    with pytest.raises(ValueError, match="fewer than n_components = 50"):
        SEDS(2, 50).fit(ts[0], Ys[0])
    with pytest.raises(ValueError, match="attractor must be finite with shape"):
        seds.fit(ts, Ys, attractor=(1.0, 2.0, 3.0))


@pytest.mark.parametrize("kwargs, match", [
    ({"n_dims": 0}, r"SEDS: n_dims = 0: must be an integer in \[1, 4096\]"),
    ({"n_components": 2.0}, r"SEDS: n_components = 2.0: must be an integer in \[1, 1024\] \(got float\)"),
    ({"margin": -1.0}, "margin = -1.0: must be a finite real number > 0"),
    ({"action_scale": float("inf")}, "action_scale = inf: must be a finite real number > 0"),
    ({"speed_gain": 0}, "speed_gain = 0: must be a finite real number > 0"),
    ({"reg_covar": True}, "reg_covar = True: must be a finite real number > 0"),
    ({"seed": -1}, "seed = -1: must be an integer ≥ 0"),
    ({"ridge": -0.1}, "ridge = -0.1: must be a finite real number ≥ 0"),
    ({"attractor": (np.nan, 0.0)}, "attractor must be finite"),
])
def test_bad_settings_raise_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SEDS(**kwargs)


def test_bad_parameters_states_and_mixtures_raise():
    seds = SEDS(2, 2)
    with pytest.raises(ValueError, match="SEDS has 8 parameters, got a vector of 3"):
        seds.set_params(np.zeros(3))
    with pytest.raises(ValueError, match="parameter 4 is not finite"):
        seds.set_params(np.r_[np.zeros(4), np.inf, np.zeros(3)])
    with pytest.raises(ValueError, match=r"X must have shape \(n, 2\)"):
        seds.velocity(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="X must be finite; row 1"):
        seds.velocity(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="obs must hold a position of 2 numbers, got 1"):
        seds.act([1.0])
    with pytest.raises(ValueError, match="priors must be positive and sum to 1"):
        seds.set_gmm([0.7, 0.7], np.zeros((2, 2)), np.stack([np.eye(2)] * 2))
    with pytest.raises(ValueError, match="covariances must be positive definite"):
        seds.set_gmm([0.5, 0.5], np.zeros((2, 2)), np.stack([np.eye(2), -np.eye(2)]))
    with pytest.raises(ValueError, match=r"means must be finite with shape \(2, 2\)"):
        seds.set_gmm([0.5, 0.5], np.zeros((3, 2)), np.stack([np.eye(2)] * 2))


# ------------------------------------------------------------------ the hallway experiment
def test_hallway_starts_lie_where_they_are_meant_to():
    from skillworks.tasks.hallway.seds import (JITTER, SedsHallwayConfig, door_starts, fit_skills,
                                               hallway_demonstrations, room_starts)
    from worlds import physics
    from worlds.layouts import FOUR_ROOMS

    rng = np.random.default_rng(0)
    ts, Ys = hallway_demonstrations(FOUR_ROOMS, 0, (3, 6), rng, 4, 0.5)
    assert len(Ys) == 4 and all(np.allclose(Y[-1], (6.5, 9.5)) for Y in Ys)
    seds, dmp, box = fit_skills(FOUR_ROOMS, 0, SedsHallwayConfig(), rng)
    assert np.allclose(seds.attractor, (6.5, 9.5)) and np.allclose(dmp.goal, (6.5, 9.5))
    cells = np.array([physics.cell_center(FOUR_ROOMS, c) for c in FOUR_ROOMS.rooms[0]])

    def in_room(P):
        return np.all(np.abs(P[:, None] - cells[None]).max(axis=2).min(axis=1) <= JITTER + 1e-12)

    P, V = room_starts(FOUR_ROOMS, 0, box, True, 50, rng)
    assert len(P) == 50 and in_room(P) and np.all((P >= box[0]) & (P <= box[1]))
    assert np.all(np.linalg.norm(V, axis=1) < 1.0)
    P, _ = room_starts(FOUR_ROOMS, 0, box, False, 50, rng, box_margin=0.5)
    assert len(P) == 50 and in_room(P)
    assert not np.any(np.all((P >= box[0] - 0.5) & (P <= box[1] + 0.5), axis=1))
    P, _ = room_starts(FOUR_ROOMS, 0, np.array([[0.0, 0.0], [13.0, 13.0]]), False, 5, rng)
    assert P.shape == (0, 2)                                        # nothing of the room outside the whole map
    P, V = door_starts(FOUR_ROOMS, 0, (3, 6))                      # the south hallway, moving north
    assert np.allclose(P, (2.5, 6.5)) and np.allclose(V, [[0.0, 0.5], [0.0, 1.0], [0.0, 2.0]])


def test_the_hallway_comparison_runs_and_checks_its_config():
    from skillworks.tasks.hallway.seds import SedsHallwayConfig, run

    out = run(SedsHallwayConfig(seeds=1, options=(0, 5), heldout_starts=3, far_starts=3))
    assert (out["heldout_starts"], out["far_starts"], out["door_starts"]) == (6, 6, 6)
    for kind in ("seds", "dmp"):
        for where in ("heldout", "far", "door"):
            assert 0.0 <= out[f"{kind}_{where}_success"] <= 1.0
            assert len(out[f"{kind}_{where}_per_seed"]) == 1
    assert 0.0 < out["seds_fit_error_mean"] < 1.5
    with pytest.raises(ValueError, match="SedsHallwayConfig: n_demos = 0: must be an integer ≥ 1"):
        SedsHallwayConfig(n_demos=0)
    with pytest.raises(ValueError, match=r"SedsHallwayConfig: near_fraction = 1.5: must be a finite real number in \(0, 1\]"):
        SedsHallwayConfig(near_fraction=1.5)
    with pytest.raises(ValueError, match=r"options must hold indices in \[0, 8\), got 8"):
        run(SedsHallwayConfig(options=(8,)))
