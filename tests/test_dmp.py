"""DMP: reproduction, generalisation, exact integration, batching, closed loop, coupling, save/load.

Every pitfall seen in existing DMP libraries is a test: the (g − y0) explosion when start = goal, a phase that has
not decayed by the end, ignored start velocity, ill-conditioned fits, isotropic noise over
weights of very different effect.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from options.core.checkpoint import CheckpointError, save
from skills.dmp import DMP, DMPError, ObstacleAvoidance, PointMass

ANCHOR_RMS = 3.1e-2  # the best peer (pydmps) on the benchmark task


def spec_demo(n: int = 500) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)
    return t, np.c_[t, 0.5 * np.sin(2 * np.pi * t)]


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


@pytest.mark.parametrize("method, bound", [("forcing", 1e-4), ("positions", 1e-5)])
def test_reproduces_spec_demo(method, bound):
    t, Y = spec_demo()
    dmp = DMP(n_dims=2, n_basis=50).imitate(t, Y, method=method)
    R = dmp.rollout()
    assert R.shape == Y.shape
    np.testing.assert_allclose(dmp.times(), t, atol=1e-12)
    err = rms(R, Y)
    assert err < ANCHOR_RMS
    assert err < bound


def test_zero_weights_match_closed_form():
    """With w = 0 and β = α/4 the system is critically damped: y = g + (A + B·t)·exp(−λt)."""
    dmp = DMP(n_dims=3, n_basis=10, duration=0.8, dt=0.004, alpha=30.0,
              start=[0.2, -1.0, 0.5], goal=[1.0, 0.0, 0.5], start_velocity=[0.5, 2.0, -1.0])
    t = dmp.times(2.0)
    lam = dmp.alpha / (2 * dmp.duration)
    A = dmp.start - dmp.goal
    B = dmp.start_velocity + lam * A
    e = np.exp(-lam * t)[:, None]
    y_exact = dmp.goal + (A + B * t[:, None]) * e
    yd_exact = (B - lam * (A + B * t[:, None])) * e
    Y, Yd = dmp.rollout(t_end=2.0, return_velocity=True)
    np.testing.assert_allclose(Y, y_exact, atol=1e-12)
    np.testing.assert_allclose(Yd, yd_exact, atol=1e-11)


def test_integration_matches_ode_solver():
    """The exact discretisation (forcing linear over a step) agrees with a tight adaptive ODE solve."""
    rng = np.random.default_rng(0)
    dmp = DMP(n_dims=2, n_basis=12, duration=1.5, dt=0.002, start=[0.0, 1.0], goal=[1.0, -1.0],
              start_velocity=[0.3, -0.2])
    dmp.weights = rng.normal(scale=50.0, size=(2, 12))
    tau = dmp.duration

    def rhs(t, x):
        y, z = x[:2], x[2:]
        f = dmp.features(dmp.phase(t)) @ dmp.weights.T
        return np.r_[z / tau, (dmp.alpha * (dmp.beta * (dmp.goal - y) - z) + f) / tau]

    t = dmp.times(2.0)
    sol = solve_ivp(rhs, (0, t[-1]), np.r_[dmp.start, tau * dmp.start_velocity], t_eval=t,
                    rtol=1e-11, atol=1e-12, method="DOP853")
    Y = dmp.rollout(t_end=2.0)
    scale = np.abs(sol.y[:2]).max()
    assert np.abs(Y - sol.y[:2].T).max() < 1e-5 * scale


def test_batched_rollout_equals_one_by_one():
    t, Y = spec_demo()
    dmp = DMP(2, 50).imitate(t, Y)
    rng = np.random.default_rng(1)
    W = dmp.weights + rng.normal(size=(100, 2, 50)) * dmp.param_scale().reshape(2, 50) * 0.05
    batch, batch_v = dmp.rollout_batch(W, return_velocity=True)
    assert batch.shape == (100, Y.shape[0], 2)
    for i in range(W.shape[0]):
        dmp.set_params(W[i].ravel())
        one, one_v = dmp.rollout(return_velocity=True)
        np.testing.assert_allclose(batch[i], one, rtol=0, atol=1e-10)
        np.testing.assert_allclose(batch_v[i], one_v, rtol=0, atol=1e-10)
    # the step-by-step integrator is an independent path to the same numbers
    stepped, stepped_v = dmp.integrate(W)
    np.testing.assert_allclose(batch, stepped, rtol=0, atol=1e-10)
    np.testing.assert_allclose(batch_v, stepped_v, rtol=0, atol=1e-9)
    # flat parameter vectors are accepted too
    np.testing.assert_array_equal(dmp.rollout_batch(W.reshape(100, -1)), batch)


def test_batched_goals_per_member():
    t, Y = spec_demo(200)
    dmp = DMP(2, 30).imitate(t, Y)
    goals = np.array([[1.0, 0.0], [2.0, 0.5], [-1.0, 1.0]])
    W = np.repeat(dmp.weights[None], 3, axis=0)
    batch = dmp.rollout_batch(W, goal=goals, t_end=1.5)
    for i, g in enumerate(goals):
        dmp.goal = g
        np.testing.assert_allclose(batch[i], dmp.rollout(t_end=1.5), atol=1e-10)


def test_phase_decayed_by_the_end():
    dmp = DMP(2, 50)
    assert dmp.phase(dmp.duration) <= 0.01 + 1e-15
    assert dmp.phase(0.0) == 1.0
    # the forcing term s·f(s) is at most s_end times the largest weight by the end
    dmp.weights = np.ones((2, 50)) * 100.0
    f_end = dmp.features(dmp.phase(dmp.duration)) @ dmp.weights.T
    assert np.all(np.abs(f_end) <= 0.01 * 100.0 + 1e-9)
    # and the last centre sits at the end of the movement
    assert dmp.centres[-1] == pytest.approx(dmp.phase(dmp.duration))


@pytest.mark.parametrize("goal", [[1.5, 0.3], [0.5, -0.4], [-1.0, 1.0]])
def test_converges_to_new_goal(goal):
    t, Y = spec_demo()
    dmp = DMP(2, 50).imitate(t, Y)
    dmp.goal = goal
    R, Rd = dmp.rollout(t_end=4.0, return_velocity=True)
    np.testing.assert_allclose(R[-1], goal, atol=1e-4)
    assert np.abs(Rd[-1]).max() < 1e-3
    assert np.all(np.isfinite(R))


def test_goal_change_adds_a_critically_damped_shift():
    """Linearity: moving the goal by Δg adds Δg·(1 − (1 + λt)·exp(−λt)), λ = α/(2τ), to the demo's rollout."""
    t, Y = spec_demo()
    dmp = DMP(2, 50).imitate(t, Y)
    before = dmp.rollout(t_end=2.0)
    delta = np.array([0.4, -0.3])
    dmp.goal = dmp.goal + delta
    lam = dmp.alpha / (2 * dmp.duration)
    tt = dmp.times(2.0)[:, None]
    np.testing.assert_allclose(dmp.rollout(t_end=2.0) - before, delta * (1 - (1 + lam * tt) * np.exp(-lam * tt)),
                               atol=1e-12)


def reach(t: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """A rest-to-rest reach, minimum-jerk in x, a bump in y that returns to its start."""
    m = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
    return scale * np.c_[m, 0.6 * np.sin(np.pi * m) ** 2]


def test_goal_scaling_stretches_the_shape():
    """With goal scaling and zero start velocity, y − y0 scales by (g − y0)/A where |A| ≥ φ; A = 0 shifts."""
    t = np.linspace(0.0, 1.0, 300)
    Y = reach(t)
    plain = DMP(2, 40).imitate(t, Y)
    dmp = DMP(2, 40, goal_scaling=True).imitate(t, Y)
    np.testing.assert_allclose(dmp.amplitude, [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(dmp.forcing_gain(), [1.0, 1.0])
    np.testing.assert_allclose(dmp.rollout(), plain.rollout(), atol=1e-12)   # the demo itself: k = 1
    dmp.start_velocity = plain.start_velocity = 0.0
    before = dmp.rollout(t_end=2.0)
    for g in ([1.7, 0.0], [-0.5, 0.3]):
        dmp.goal = plain.goal = g
        after = dmp.rollout(t_end=2.0)
        np.testing.assert_allclose(after[:, 0], g[0] * before[:, 0], atol=1e-12)   # x: stretched (mirrored)
        np.testing.assert_allclose(after[:, 1], plain.rollout(t_end=2.0)[:, 1], atol=1e-12)   # y: A = 0, shift
        np.testing.assert_allclose(after[-1], g, atol=1e-3)
    # the gain is continuous and its slope bounded by 1/φ, also around A ≈ 0
    dmp.amplitude = [1.0, 1e-9]
    g = np.c_[np.ones(201), np.linspace(-1, 1, 201)]
    k = dmp.forcing_gain(g, np.zeros(2))[:, 1]
    assert np.abs(np.diff(k) / np.diff(g[:, 1])).max() <= 1 / dmp.floor + 1e-9


def test_goal_scaling_fits_demos_of_different_amplitude():
    t = np.linspace(0.0, 1.0, 201)
    demos = [reach(t, s) + np.c_[0 * t, 0.3 * s * t] for s in (1.0, 2.0)]   # y ends displaced too
    for method in ("forcing", "positions"):
        dmp = DMP(2, 40, goal_scaling=True).imitate([t, t], demos, method=method)
        for Yj in demos:
            dmp.start, dmp.goal = Yj[0], Yj[-1]
            assert rms(dmp.rollout(), Yj) < 2e-3
    W = np.repeat(dmp.weights[None], 2, axis=0)
    goals = np.array([[1.5, 0.0], [-1.0, 0.2]])
    batch = dmp.rollout_batch(W, goal=goals)
    for i in range(2):
        dmp.goal = goals[i]
        np.testing.assert_allclose(batch[i], dmp.rollout(), atol=1e-10)


def test_start_equals_goal_in_one_dimension():
    """The demo returns to its start in y: weights stay bounded and continuous in the goal."""
    t = np.linspace(0.0, 1.0, 300)
    Y = np.c_[t, 0.3 * np.sin(np.pi * t) ** 2]
    Y[-1, 1] = Y[0, 1]                     # start = goal exactly
    dmp = DMP(2, 40).imitate(t, Y)
    assert dmp.goal[1] == dmp.start[1]
    assert np.all(np.isfinite(dmp.weights))
    assert np.abs(dmp.weights).max() < 1e4            # pydmps: 1e18 on such a demo
    assert rms(dmp.rollout(), Y) < 1e-3
    # a goal a hair away from the start gives (almost) the same weights: no 1/(g − y0) blow-up
    Y2 = Y.copy()
    Y2[-1, 1] += 1e-12
    w2 = DMP(2, 40).imitate(t, Y2).weights
    np.testing.assert_allclose(w2, dmp.weights, rtol=1e-5, atol=1e-3)
    # and a new goal in that dimension is reached
    dmp.goal = [1.0, 0.4]
    np.testing.assert_allclose(dmp.rollout(t_end=4.0)[-1], [1.0, 0.4], atol=1e-4)


def test_start_velocity_honoured():
    t, Y = spec_demo()
    dmp = DMP(2, 50).imitate(t, Y)
    np.testing.assert_allclose(dmp.start_velocity, [1.0, np.pi], rtol=1e-4)
    R, Rd = dmp.rollout(return_velocity=True)
    np.testing.assert_allclose(Rd[0], dmp.start_velocity, atol=1e-12)
    # the initial slope on a fine grid is the start velocity (up to O(dt) from the acceleration)
    dmp.dt = 1e-4
    R = dmp.rollout(t_end=0.01)
    np.testing.assert_allclose((R[1] - R[0]) / dmp.dt, dmp.start_velocity, rtol=5e-3)
    # from rest: zero slope at the start
    dmp.start_velocity = 0.0
    R0, Rd0 = dmp.rollout(t_end=0.01, return_velocity=True)
    np.testing.assert_array_equal(Rd0[0], 0.0)
    assert np.abs((R0[1] - R0[0]) / dmp.dt).max() < 1e-2


def test_ill_conditioned_fit_stays_bounded_with_ridge():
    """200 basis functions on 40 noisy samples: the ridge solution obeys λ‖w‖² ≤ ‖b‖²."""
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 40)
    Y = np.c_[t, np.sin(3 * t)] + rng.normal(scale=1e-3, size=(40, 2))
    ridge = 1e-6
    for method in ("forcing", "positions"):
        dmp = DMP(2, 200).imitate(t, Y, ridge=ridge, method=method)
        if method == "forcing":
            V = np.gradient(Y, t, axis=0, edge_order=2)
            A = np.gradient(V, t, axis=0, edge_order=2)
            F = dmp.features(dmp.phase(t))
            b = A - dmp.alpha * (dmp.beta * (Y[-1] - Y) - V)
        else:
            m = dmp._compute_maps(t, 1.0)
            F = m.phi_y
            b = Y - (np.outer(m.start_y, Y[0]) + np.outer(m.vel_y, dmp.start_velocity) + np.outer(m.goal_y, Y[-1]))
        lam = ridge * np.sum(F * F) / 200
        for d in range(2):
            w = dmp.weights[d]
            assert lam * w @ w + np.sum((F @ w - b[:, d]) ** 2) <= np.sum(b[:, d] ** 2) * (1 + 1e-9)
        R = dmp.rollout(t_end=2.0)
        assert np.all(np.isfinite(R)) and np.abs(R).max() < 10.0
        assert rms(dmp.rollout(), Y) < 0.05


def test_one_dimensional_demo_as_a_flat_array():
    t = np.linspace(0.0, 2.0, 150)
    y = np.cos(t)
    dmp = DMP(1, 20).imitate(t, y)
    assert dmp.duration == pytest.approx(2.0) and dmp.dt == pytest.approx(2.0 / 149)
    assert dmp.rollout().shape == (150, 1)
    assert rms(dmp.rollout(), y[:, None]) < 1e-3


def test_duration_change_is_a_time_scaling():
    t, Y = spec_demo(101)
    dmp = DMP(2, 30).imitate(t, Y)
    dmp.start_velocity = 0.0
    fast = dmp.rollout()
    dmp.duration, dmp.dt = 2.0, 2 * dmp.dt
    slow = dmp.rollout()
    np.testing.assert_allclose(slow, fast, atol=1e-12)
    np.testing.assert_allclose(dmp.times()[-1], 2.0)


def test_several_demonstrations():
    """Two demos of the same shape at different speeds: one weight set reproduces both."""
    shape = lambda x: np.c_[x, 0.4 * np.sin(2 * np.pi * x) * x]  # noqa: E731
    t1 = np.linspace(0.0, 1.0, 201)
    t2 = np.linspace(0.0, 2.0, 401)
    for method in ("forcing", "positions"):
        dmp = DMP(2, 40).imitate([t1, t2], [shape(t1), shape(t2 / 2)], method=method)
        assert dmp.duration == pytest.approx(1.5)
        for tj, Yj in ((t1, shape(t1)), (t2, shape(t2 / 2))):
            dmp.duration, dmp.dt = tj[-1], tj[1] - tj[0]
            dmp.start_velocity = np.gradient(Yj, tj, axis=0, edge_order=2)[0]
            assert rms(dmp.rollout(), Yj) < 2e-3


def test_param_scale_equalises_effect_of_each_weight():
    t, Y = spec_demo(200)
    dmp = DMP(2, 50).imitate(t, Y)
    scale = dmp.param_scale()
    assert scale.shape == dmp.get_params().shape
    assert scale.max() / scale.min() > 70          # the raw effects differ by far more than 70×
    base = dmp.rollout()
    theta = dmp.get_params()
    for i in (0, 7, 25, 49, 50 + 30, 99):
        th = theta.copy()
        th[i] += scale[i]
        dmp.set_params(th)
        d = i // 50
        assert np.sqrt(np.mean((dmp.rollout()[:, d] - base[:, d]) ** 2)) == pytest.approx(1.0, rel=1e-9)
    dmp.set_params(theta)


def test_save_load_identical_rollouts(tmp_path):
    t, Y = spec_demo()
    dmp = DMP(2, 50, kp=300.0).imitate(t, Y)
    dmp.goal = [1.2, 0.1]
    path = dmp.save(tmp_path / "dmp")
    back = DMP.load(path)
    np.testing.assert_array_equal(back.rollout(), dmp.rollout())
    np.testing.assert_array_equal(back.get_params(), dmp.get_params())
    assert back.config() == dmp.config()
    # a file of another kind, and parameters that do not fit
    other = save(tmp_path / "other", "policy", 1, {}, {"params": np.zeros(3)})
    with pytest.raises(CheckpointError, match="expected a 'dmp'"):
        DMP.load(other)
    wrong = save(tmp_path / "wrong", "dmp", 1, dmp.config(), {"params": np.zeros(7)})
    with pytest.raises(CheckpointError, match="do not fit"):
        DMP.load(wrong)
    future = save(tmp_path / "future", "dmp", 99, dmp.config(), {"params": dmp.get_params()})
    with pytest.raises(CheckpointError, match="version"):
        DMP.load(future)


def test_bad_input_raises_specific_errors():
    t, Y = spec_demo(50)
    dmp = DMP(2, 10)
    with pytest.raises(DMPError, match=r"expected shape \(50, 2\)"):
        dmp.imitate(t, Y[:, :1])
    with pytest.raises(DMPError, match=r"expected shape \(50, 2\)"):
        dmp.imitate(t, Y.T)
    with pytest.raises(DMPError, match="time must be 1-D"):
        dmp.imitate(t[:, None], Y)
    bad = Y.copy()
    bad[7, 1] = np.nan
    with pytest.raises(DMPError, match="sample 7 is not finite"):
        dmp.imitate(t, bad)
    t_bad = t.copy()
    t_bad[10] = t_bad[9]
    with pytest.raises(DMPError, match="strictly increasing"):
        dmp.imitate(t_bad, Y)
    with pytest.raises(DMPError, match="at least 3 samples"):
        dmp.imitate(t[:2], Y[:2])
    with pytest.raises(DMPError, match="method"):
        dmp.imitate(t, Y, method="magic")
    with pytest.raises(DMPError, match="ridge"):
        dmp.imitate(t, Y, ridge=-1.0)
    with pytest.raises(DMPError, match=r"weights must have shape \(pop, 2, 10\)"):
        dmp.rollout_batch(np.zeros((5, 3, 10)))
    with pytest.raises(DMPError, match="goal must have shape"):
        dmp.goal = [1.0, 2.0, 3.0]
    with pytest.raises(DMPError, match="goal must be finite"):
        dmp.goal = [1.0, np.inf]
    with pytest.raises(DMPError, match="duration"):
        dmp.duration = 0.0
    with pytest.raises(ValueError, match="has 20 parameters"):
        dmp.set_params(np.zeros(19))
    with pytest.raises(ValueError, match=r"DMP: n_basis = 1: must be an integer in \[2, 10000\]"):
        DMP(2, 1)
    with pytest.raises(ValueError, match="DMP: control = 'torque': must be one of 'force', 'velocity'"):
        DMP(2, 10, control="torque")
    with pytest.raises(DMPError, match="observation must hold position and velocity"):
        dmp.act(np.zeros(3))


def fitted_tracker(coupling=None, goal_scaling=False) -> DMP:
    t, Y = spec_demo(251)
    dmp = DMP(2, 30, kp=900.0, kd=60.0, feedforward=1.0, goal_scaling=goal_scaling).imitate(t, Y)
    dmp.coupling = coupling
    return dmp


@pytest.mark.parametrize("coupling, goal_scaling", [(None, False), (None, True),
                                                    (ObstacleAvoidance([[0.5, 0.45]], distance=0.2), False)])
def test_closed_loop_batch_equals_act_loop(coupling, goal_scaling):
    dmp = fitted_tracker(coupling, goal_scaling)
    dmp.goal = [1.3, 0.2]
    rng = np.random.default_rng(3)
    W = dmp.weights + rng.normal(size=(4, 2, 30)) * dmp.param_scale().reshape(2, 30) * 0.02
    plant = PointMass(dt=dmp.dt, mass=1.0)
    res = dmp.rollout_closed_loop(W, plant)
    for i in range(W.shape[0]):
        dmp.set_params(W[i].ravel())
        dmp.reset({"position": dmp.start, "velocity": dmp.start_velocity})
        p, v = dmp.start.copy(), dmp.start_velocity.copy()
        for k in range(res.t.size - 1):
            u = dmp.act(np.r_[p, v])
            np.testing.assert_allclose(u, res.commands[i, k], rtol=1e-9, atol=1e-8)
            p, v = plant(p[None], v[None], u[None])
            p, v = p[0], v[0]
        np.testing.assert_allclose(p, res.positions[i, -1], atol=1e-9)


def test_closed_loop_tracks_the_dmp():
    dmp = fitted_tracker()
    plant = PointMass(dt=dmp.dt, mass=1.0)
    offset = dmp.rollout_closed_loop(None, plant, position=dmp.start + [0.02, -0.02])
    exact = dmp.rollout_closed_loop(None, plant)
    err = np.linalg.norm(offset.positions - offset.desired, axis=-1)[0]
    err0 = np.linalg.norm(exact.positions - exact.desired, axis=-1)[0]
    assert err[0] == pytest.approx(np.hypot(0.02, 0.02))
    assert err0.max() < 5e-3                       # O(dt) lag of the sampled PD law, matched mass
    half = len(err) // 2
    np.testing.assert_allclose(err[half:], err0[half:], atol=1e-4)   # the start offset is gone
    # a heavier plant than the feed-forward assumes still follows, less closely
    heavy = dmp.rollout_closed_loop(None, PointMass(dt=dmp.dt, mass=3.0))
    err3 = np.linalg.norm(heavy.positions - heavy.desired, axis=-1)[0]
    assert 1e-2 < err3.max() < 0.1
    np.testing.assert_allclose(dmp.rollout_closed_loop(None, plant, t_end=3.0).positions[0, -1], dmp.goal,
                               atol=1e-3)


def test_velocity_control_of_a_kinematic_agent():
    """control="velocity": u = (ẏ_d + k_p(y_d − p))/scale; batch = act loop; the agent follows."""
    t, Y = spec_demo(251)
    dmp = DMP(2, 30, kp=50.0, control="velocity", action_scale=2.0).imitate(t, Y)

    def kinematic(p, v, u):
        return p + dmp.dt * 2.0 * u, 2.0 * u

    # reset(obs) starts the DMP at the agent: no position error in the first command
    dmp.reset(np.r_[dmp.start + 0.05, dmp.start_velocity, 7.0, 7.0])   # extra entries (a goal) are ignored
    np.testing.assert_allclose(dmp.act(np.r_[dmp.start + 0.05, dmp.start_velocity]), dmp.start_velocity / 2.0)
    # reset() starts it at its own start; the agent, offset, is pulled onto it
    res = dmp.rollout_closed_loop(None, kinematic, position=dmp.start + 0.05)
    dmp.reset()
    p, v = dmp.start + 0.05, dmp.start_velocity
    for k in range(res.t.size - 1):
        u = dmp.act({"position": p, "velocity": v})
        np.testing.assert_allclose(u, res.commands[0, k], rtol=1e-9, atol=1e-9)
        p, v = kinematic(p, v, u)
    err = np.linalg.norm(res.positions[0] - res.desired[0], axis=-1)
    assert err[-1] < 0.02 < err[0]
    # the documented clip: every command within ±action_limit, batch still equal to act
    dmp.action_limit = 0.5
    res = dmp.rollout_closed_loop(None, kinematic)
    assert np.abs(res.commands).max() == 0.5
    dmp.reset()
    p, v = dmp.start, dmp.start_velocity
    for k in range(res.t.size - 1):
        u = dmp.act(np.r_[p, v])
        np.testing.assert_allclose(u, res.commands[0, k], rtol=1e-9, atol=1e-9)
        p, v = kinematic(p, v, u)


@pytest.mark.parametrize("action_type", ["velocity", "force"])
def test_tracks_a_pymunk_agent_in_four_rooms(action_type):
    """The skill drives the pymunk disk of worlds/FourRooms-v0 to a point in its room."""
    four_rooms = pytest.importorskip("worlds.four_rooms")
    env = four_rooms.FourRoomsEnv(action_type=action_type)
    obs, _ = env.reset(seed=0, options={"start": (1, 1)})
    goal = obs[:2] + np.array([2.5, -2.0])
    if action_type == "velocity":
        gains = dict(kp=2.0, control="velocity", action_scale=2.0)      # max_speed
    else:
        gains = dict(kp=100.0, kd=25.0, feedforward=1.0, action_scale=10.0)  # max_force; dead band friction/kp
    dmp = DMP(2, 10, duration=3.0, dt=0.1, start=obs[:2], goal=goal, action_limit=1.0, **gains)
    dmp.reset(obs)
    for _ in range(60):
        obs, *_ = env.step(dmp.act(obs).astype(np.float32))
    env.close()
    assert np.linalg.norm(obs[:2] - goal) < 0.05


def test_constant_coupling_shifts_the_equilibrium():
    """Steady state of τż = αβ(g − y) − αz + C: y∞ = g + C/(αβ)."""
    dmp = DMP(2, 10, start=[0.0, 0.0], goal=[1.0, 1.0])
    c = np.array([5.0, -3.0])
    Y, _ = dmp.integrate(t_end=5.0, coupling=lambda y, z, t: np.broadcast_to(c, y.shape))
    np.testing.assert_allclose(Y[0, -1], dmp.goal + c / (dmp.alpha * dmp.beta), atol=1e-6)


def test_obstacle_avoidance_keeps_distance():
    dmp = DMP(2, 10, start=[0.0, 0.0], goal=[1.0, 0.0], start_velocity=[1.0, 0.0])
    obstacle = np.array([0.5, 0.01])
    free = dmp.rollout(t_end=2.0)
    Y, _ = dmp.integrate(t_end=2.0, coupling=ObstacleAvoidance(obstacle))
    d_free = np.linalg.norm(free - obstacle, axis=1).min()
    d_avoid = np.linalg.norm(Y[0] - obstacle, axis=1).min()
    assert d_free < 0.02
    assert d_avoid > 0.05
    assert Y[0, -1, 1] < 0.0 or Y[0, :, 1].min() < -0.04   # it passes on the side away from the obstacle
    np.testing.assert_allclose(Y[0, -1], dmp.goal, atol=1e-2)
    # far obstacles and obstacles behind the motion do nothing
    far = ObstacleAvoidance([[0.5, 5.0]], distance=0.1)
    np.testing.assert_allclose(dmp.integrate(t_end=2.0, coupling=far)[0][0], free, atol=1e-12)


def test_obstacle_avoidance_in_three_dimensions():
    dmp = DMP(3, 10, start=[0.0, 0.0, 0.0], goal=[1.0, 0.0, 0.0], start_velocity=[1.0, 0.0, 0.0])
    obstacles = np.array([[0.5, 0.01, 0.01], [0.8, -0.2, 0.0]])
    free = dmp.rollout(t_end=2.0)
    Y, _ = dmp.integrate(t_end=2.0, coupling=ObstacleAvoidance(obstacles))
    d_free = np.linalg.norm(free[:, None] - obstacles, axis=-1).min(axis=0)
    d_avoid = np.linalg.norm(Y[0][:, None] - obstacles, axis=-1).min(axis=0)
    assert d_free[0] < 0.02 and d_avoid[0] > 0.1
    assert d_avoid[1] >= d_free[1] - 1e-9
    np.testing.assert_allclose(Y[0, -1], dmp.goal, atol=1e-6)
