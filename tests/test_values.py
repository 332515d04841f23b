"""Shared value estimators against exact truth: random-walk chains, hand-computed SMDP targets, equivalences."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from options.core import checkpoint
from options.core.transition import Transition
from options.core.values import (
    TD0,
    Linear,
    MonteCarlo,
    NStepTD,
    ObservationError,
    Tabular,
    TDLambda,
    TransitionError,
    discounted_returns,
    load_estimator,
)

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- random-walk chains


def walk_episodes(n: int, gamma: float, left: float, right: float, n_episodes: int, seed: int,
                  max_steps: int | None = None) -> list[list[Transition]]:
    """Random walk over states 1..n (0 and n+1 terminal), start in the middle, ±1 with probability 1/2.

    Reward ``left`` on stepping into 0, ``right`` into n+1.  ``max_steps`` truncates episodes.
    """
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n_episodes):
        s, ep, i = (n + 1) // 2, [], 0
        while True:
            s2 = s + (1 if rng.random() < 0.5 else -1)
            term = s2 in (0, n + 1)
            r = left if s2 == 0 else right if s2 == n + 1 else 0.0
            trunc = not term and max_steps is not None and i + 1 == max_steps
            ep.append(Transition.step(s, 0, r, s2, gamma, terminated=term, truncated=trunc))
            s, i = s2, i + 1
            if term or trunc:
                break
        episodes.append(ep)
    return episodes


def walk_truth(n: int, gamma: float, left: float, right: float) -> np.ndarray:
    """``v = (I − γP)^{-1} r`` over all n+2 states (terminals 0)."""
    P = np.zeros((n, n))
    r = np.zeros(n)
    for i in range(n):  # state i+1
        if i > 0:
            P[i, i - 1] = 0.5
        else:
            r[i] += 0.5 * left
        if i < n - 1:
            P[i, i + 1] = 0.5
        else:
            r[i] += 0.5 * right
    v = np.linalg.solve(np.eye(n) - gamma * P, r)
    return np.concatenate([[0.0], v, [0.0]])


def walk_visits(n: int) -> np.ndarray:
    """Expected visits to each non-terminal state per episode (from the middle start)."""
    P = np.zeros((n, n))
    for i in range(n):
        if i > 0:
            P[i, i - 1] = 0.5
        if i < n - 1:
            P[i, i + 1] = 0.5
    start = np.zeros(n)
    start[(n + 1) // 2 - 1] = 1.0
    return np.linalg.solve((np.eye(n) - P).T, start)


def feed(est, episodes) -> None:
    for ep in episodes:
        for t in ep:
            est.update(t)


def one_hot(n: int):
    eye = np.eye(n)
    return lambda s: eye[s]


def test_truth_matches_closed_form():
    """The linear solve reproduces Sutton & Barto's 5-state values 1/6 … 5/6."""
    np.testing.assert_allclose(walk_truth(5, 1.0, 0.0, 1.0)[1:-1], np.arange(1, 6) / 6, atol=1e-12)


CHAIN5 = dict(n=5, gamma=1.0, left=0.0, right=1.0)
CHAIN19 = dict(n=19, gamma=0.9, left=-1.0, right=1.0)
CHAINS = {"walk5": CHAIN5, "walk19": CHAIN19}

# the constant step sizes are multiplied by the chain's scale: the 19-state chain needs larger steps
ESTIMATORS = {
    "mc_first_1/n": lambda rep, a: MonteCarlo(rep, first_visit=True),
    "mc_every_1/n": lambda rep, a: MonteCarlo(rep, first_visit=False),
    "td0": lambda rep, a: TD0(rep, alpha=0.01 * a),
    "nstep4": lambda rep, a: NStepTD(rep, n=4, alpha=0.004 * a),
    "tdlambda_acc": lambda rep, a: TDLambda(rep, lam=0.8, alpha=0.0025 * a),
    "tdlambda_repl": lambda rep, a: TDLambda(rep, lam=0.8, alpha=0.0025 * a, traces="replacing"),
}


@functools.cache
def cached_walk(chain: str, n_episodes: int) -> list[list[Transition]]:
    return walk_episodes(**CHAINS[chain], n_episodes=n_episodes, seed=1)


@pytest.mark.parametrize("chain, n_episodes, scale", [("walk5", 3000, 1.0), ("walk19", 600, 2.0)])
@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_random_walk_converges_to_analytic_values(name, chain, n_episodes, scale):
    """RMS error to (I − γP)^{-1} r: < 0.025 for 1/n averages, < 0.04 for constant α (noise ∝ √α)."""
    n = CHAINS[chain]["n"]
    truth = walk_truth(**CHAINS[chain])
    est = ESTIMATORS[name](Tabular(n + 2), scale)
    feed(est, cached_walk(chain, n_episodes))
    v = est.values()
    assert v[0] == 0.0 and v[-1] == 0.0, "terminal states must never be updated"
    rms = np.sqrt(np.mean((v[1:-1] - truth[1:-1]) ** 2))
    tol = 0.025 if name.endswith("1/n") else 0.04
    assert rms < tol, f"{name}: RMS error {rms:.4f} ≥ {tol}"


CONST_ALPHA = {
    "mc_first": lambda rep: MonteCarlo(rep, first_visit=True, alpha=0.05),
    "mc_every": lambda rep: MonteCarlo(rep, first_visit=False, alpha=0.02),
    "td0": lambda rep: TD0(rep, alpha=0.1),
    "nstep3": lambda rep: NStepTD(rep, n=3, alpha=0.1),
    "tdlambda_acc": lambda rep: TDLambda(rep, lam=0.7, alpha=0.05),
    "tdlambda_repl": lambda rep: TDLambda(rep, lam=0.7, alpha=0.05, traces="replacing"),
    "tdlambda_offline": lambda rep: TDLambda(rep, lam=0.7, alpha=0.05, online=False),
}


@pytest.mark.parametrize("name", list(CONST_ALPHA))
def test_linear_one_hot_agrees_with_tabular(name):
    episodes = walk_episodes(**CHAIN19, n_episodes=40, seed=2, max_steps=60)
    tab = CONST_ALPHA[name](Tabular(21))
    lin = CONST_ALPHA[name](Linear(one_hot(21), 21))
    feed(tab, episodes)
    feed(lin, episodes)
    assert np.abs(tab.values()).max() > 0.05
    np.testing.assert_allclose(lin.values(range(21)), tab.values(), rtol=0, atol=1e-12)


def test_linear_coarse_features_reach_td_and_mc_fixed_points():
    """State aggregation (+ bias): TD(0) → the TD fixed point, every-visit MC → the μ-weighted projection."""
    n, gamma = 19, 0.9
    groups = np.minimum(np.arange(n) // 5, 3)  # 4 groups of states 1..19

    def features(s):
        x = np.zeros(5)
        x[4] = 1.0
        if 1 <= s <= n:
            x[groups[s - 1]] = 1.0
        return x

    X = np.array([features(s) for s in range(1, n + 1)])
    truth = walk_truth(n, gamma, -1.0, 1.0)[1:-1]
    mu = walk_visits(n)
    P = np.zeros((n + 2, n + 2))
    for s in range(1, n + 1):
        P[s, s - 1] = P[s, s + 1] = 0.5
    Xall = np.array([features(s) for s in range(n + 2)]) * np.r_[0, np.ones(n), 0][:, None]
    r = np.zeros(n)
    r[0], r[-1] = -0.5, 0.5
    # TD fixed point: X^T D (r + γ P X w − X w) = 0 (terminal values 0)
    A = X.T @ (mu[:, None] * (X - gamma * P[1:-1] @ Xall))
    b = X.T @ (mu * r)
    w_td = np.linalg.lstsq(A, b, rcond=None)[0]
    w_mc = np.linalg.lstsq(np.sqrt(mu)[:, None] * X, np.sqrt(mu) * truth, rcond=None)[0]
    v_td, v_mc = X @ w_td, X @ w_mc
    assert np.abs(v_td - v_mc).max() > 0.05, "the two fixed points must differ for the test to mean anything"

    episodes = walk_episodes(n, gamma, -1.0, 1.0, n_episodes=1500, seed=3)
    td = TD0(Linear(features, 5), alpha=0.002)
    mc = MonteCarlo(Linear(features, 5), first_visit=False, alpha=0.0005)
    avg_td, avg_mc = np.zeros(5), np.zeros(5)
    for i, ep in enumerate(episodes):
        feed(td, [ep])
        feed(mc, [ep])
        if i >= 500:
            avg_td += td.weights / 1000
            avg_mc += mc.weights / 1000
    assert np.abs(X @ avg_td - v_td).max() < 0.03
    assert np.abs(X @ avg_mc - v_mc).max() < 0.03


# --------------------------------------------------------------------------- SMDP semantics


def smdp_transition(terminated=False):
    return Transition.from_rewards(0, "opt", [1.0, 2.0, 3.0], 1, gamma=0.9, terminated=terminated)


def test_option_transition_carries_discounted_reward_and_gamma_k():
    t = smdp_transition()
    assert t.reward == pytest.approx(1.0 + 0.9 * 2.0 + 0.81 * 3.0)
    assert t.discount == pytest.approx(0.9 ** 3) and t.k == 3


@pytest.mark.parametrize("make", [lambda rep: TD0(rep, alpha=0.5), lambda rep: NStepTD(rep, n=1, alpha=0.5),
                                  lambda rep: NStepTD(rep, n=5, alpha=0.5),
                                  lambda rep: TDLambda(rep, lam=0.9, alpha=0.5)],
                         ids=["td0", "nstep1", "nstep5", "tdlambda"])
@pytest.mark.parametrize("terminated", [False, True])
def test_smdp_td_target_matches_hand_computation(make, terminated):
    rep = Tabular(2)
    rep.weights[:] = [0.5, 2.0]
    est = make(rep)
    t = smdp_transition(terminated)
    est.update(Transition(t.obs, t.action, t.reward, t.next_obs, t.discount, t.terminated, True, t.k)
               if not terminated else t)  # end the episode so n-step flushes
    reward = 1.0 + 0.9 * 2.0 + 0.81 * 3.0
    target = reward + (0.0 if terminated else 0.729 * 2.0)
    assert est.value(0) == pytest.approx(0.5 + 0.5 * (target - 0.5), abs=1e-12)
    assert est.value(1) == 2.0


def test_monte_carlo_option_returns_and_no_bootstrap_after_termination():
    """Episode: option (3 steps) then a primitive that terminates with reward 10 (the goal reward is kept)."""
    gamma = 0.9
    ep = [Transition.from_rewards(0, "o", [1.0, 2.0, 3.0], 1, gamma),
          Transition.step(1, "a", 10.0, 2, gamma, terminated=True)]
    rep = Tabular(3)
    rep.weights[2] = 100.0  # a terminal value must never leak into the return
    mc = MonteCarlo(rep)
    feed(mc, [ep])
    g1 = 10.0
    g0 = 1.0 + 0.9 * 2.0 + 0.81 * 3.0 + 0.729 * g1
    np.testing.assert_allclose(mc.values(), [g0, g1, 100.0], atol=1e-12)
    np.testing.assert_allclose(MonteCarlo.returns(ep), [g0, g1], atol=1e-12)


def test_terminated_transition_with_positive_discount_is_refused():
    bad = Transition(0, 0, 1.0, 1, 0.9, terminated=True)
    for est in (TD0(Tabular(2), 0.1), NStepTD(Tabular(2), 2, 0.1), TDLambda(Tabular(2), 0.5, 0.1),
                MonteCarlo(Tabular(2))):
        with pytest.raises(TransitionError, match="terminated transition has discount 0.9"):
            est.update(bad)
    with pytest.raises(TransitionError, match=r"discount 1.5 outside \[0, 1\]"):
        TD0(Tabular(2), 0.1).update(Transition(0, 0, 1.0, 1, 1.5))
    with pytest.raises(TransitionError, match="reward nan"):
        TD0(Tabular(2), 0.1).update(Transition(0, 0, float("nan"), 1, 0.5))


def test_terminal_observation_is_never_evaluated():
    """A terminal next_obs outside the table (or None) is fine: discount 0 means no lookup."""
    est = TD0(Tabular(2), alpha=1.0)
    est.update(Transition.step(1, 0, 3.0, None, 0.9, terminated=True))
    assert est.value(1) == 3.0


def test_monte_carlo_truncation_bootstraps_from_current_estimate_or_not():
    ep = [Transition.step(0, 0, 1.0, 1, 0.5), Transition.step(1, 0, 2.0, 2, 0.5, truncated=True)]
    for boot, v2 in ((True, 8.0), (False, 0.0)):
        rep = Tabular(3)
        rep.weights[2] = 8.0
        mc = MonteCarlo(rep, first_visit=False, bootstrap_truncated=boot)
        feed(mc, [ep])
        g1 = 2.0 + 0.5 * v2
        np.testing.assert_allclose(mc.values()[:2], [1.0 + 0.5 * g1, g1], atol=1e-12)


def test_first_visit_and_every_visit_differ_as_by_hand():
    """Episode 0 → 1 → 0 → 1 → end (γ = 1, reward 1 per step): returns 4, 3, 2, 1."""
    states = [0, 1, 0, 1]
    ep = [Transition.step(s, 0, 1.0, states[i + 1] if i < 3 else 2, 1.0, terminated=i == 3)
          for i, s in enumerate(states)]
    first, every = MonteCarlo(Tabular(3)), MonteCarlo(Tabular(3), first_visit=False)
    feed(first, [ep])
    feed(every, [ep])
    np.testing.assert_allclose(first.values(), [4.0, 3.0, 0.0])
    np.testing.assert_allclose(every.values(), [3.0, 2.0, 0.0])
    # linear first-visit compares observations by value
    lin = MonteCarlo(Linear(one_hot(3), 3), first_visit=True, alpha=1.0)
    feed(lin, [ep])
    np.testing.assert_allclose(lin.values(range(3)), [4.0, 3.0, 0.0])


# --------------------------------------------------------------------------- equivalences


def mixed_stream(seed: int) -> list[list[Transition]]:
    """Walk episodes with option-like transitions of random duration and some truncations."""
    rng = np.random.default_rng(seed)
    out = []
    for ep in walk_episodes(**CHAIN19, n_episodes=30, seed=seed, max_steps=40):
        new = []
        for t in ep:
            k = int(rng.integers(1, 4))
            rewards = [t.reward] + list(rng.normal(size=k - 1))
            new.append(Transition.from_rewards(t.obs, 0, rewards, t.next_obs, 0.9, t.terminated, t.truncated))
        out.append(new)
    return out


@pytest.mark.parametrize("rep_kind", ["tabular", "linear"])
def test_nstep_with_n1_equals_td0_exactly(rep_kind):
    make = (lambda: Tabular(21)) if rep_kind == "tabular" else (lambda: Linear(one_hot(21), 21))
    a, b = TD0(make(), alpha=0.3), NStepTD(make(), n=1, alpha=0.3)
    episodes = mixed_stream(4)
    feed(a, episodes)
    feed(b, episodes)
    assert np.abs(a.weights).max() > 0.1
    assert np.array_equal(a.weights, b.weights)


@pytest.mark.parametrize("traces", ["accumulating", "replacing"])
@pytest.mark.parametrize("rep_kind", ["tabular", "linear"])
def test_tdlambda_with_lambda0_equals_td0_exactly(traces, rep_kind):
    make = (lambda: Tabular(21)) if rep_kind == "tabular" else (lambda: Linear(one_hot(21), 21))
    a, b = TD0(make(), alpha=0.3), TDLambda(make(), lam=0.0, alpha=0.3, traces=traces)
    episodes = mixed_stream(5)
    feed(a, episodes)
    feed(b, episodes)
    assert np.array_equal(a.weights, b.weights)


@pytest.mark.parametrize("rep_kind", ["tabular", "linear"])
def test_offline_tdlambda1_equals_every_visit_monte_carlo(rep_kind):
    """Offline TD(1), accumulating traces ≡ every-visit constant-α MC (truncated episodes bootstrapped)."""
    make = (lambda: Tabular(21)) if rep_kind == "tabular" else (lambda: Linear(one_hot(21), 21))
    td, mc = TDLambda(make(), lam=1.0, alpha=0.02, online=False), MonteCarlo(make(), first_visit=False, alpha=0.02)
    episodes = mixed_stream(6)
    feed(td, episodes)
    feed(mc, episodes)
    assert np.abs(mc.weights).max() > 0.1
    np.testing.assert_allclose(td.weights, mc.weights, rtol=0, atol=1e-12)


def test_online_tdlambda1_is_close_to_monte_carlo_for_small_alpha():
    td, mc = TDLambda(Tabular(21), lam=1.0, alpha=0.002), MonteCarlo(Tabular(21), first_visit=False, alpha=0.002)
    episodes = mixed_stream(7)
    feed(td, episodes)
    feed(mc, episodes)
    assert np.abs(td.weights - mc.weights).max() < 0.02 * np.abs(mc.weights).max()


def test_nstep_longer_than_episode_is_monte_carlo():
    """With n ≥ T and no repeated state, n-step TD updates every state towards its full return."""
    ep = [Transition.from_rewards(s, 0, [float(s), 1.0], s + 1, 0.8, terminated=s == 4) for s in range(5)]
    ns, mc = NStepTD(Tabular(6), n=10, alpha=0.3), MonteCarlo(Tabular(6), first_visit=False, alpha=0.3)
    feed(ns, [ep, ep])
    feed(mc, [ep, ep])
    np.testing.assert_allclose(ns.values(), mc.values(), rtol=0, atol=1e-12)


def test_nstep_waits_for_n_transitions_then_flushes_at_episode_end():
    rep = Tabular(4)
    rep.weights[:] = [0.0, 0.0, 0.0, 5.0]
    est = NStepTD(rep, n=2, alpha=1.0)
    est.update(Transition.step(0, 0, 1.0, 1, 0.5))
    assert est.values()[0] == 0.0  # one transition seen: nothing to update yet
    est.update(Transition.step(1, 0, 2.0, 2, 0.5))
    assert est.values()[0] == pytest.approx(1.0 + 0.5 * 2.0 + 0.25 * 0.0)  # G = r0 + γ r1 + γ² V(2)
    est.update(Transition.step(2, 0, 4.0, 3, 0.5, truncated=True))
    v = est.values()
    assert v[1] == pytest.approx(2.0 + 0.5 * 4.0 + 0.25 * 5.0)
    assert v[2] == pytest.approx(4.0 + 0.5 * 5.0)
    assert v[3] == 5.0


# --------------------------------------------------------------------------- returns helper


def test_discounted_returns_from_rewards_and_from_transitions():
    np.testing.assert_allclose(discounted_returns([1.0, 0.0, 2.0], gamma=0.5), [1.5, 1.0, 2.0])
    np.testing.assert_allclose(discounted_returns([1.0, 2.0], gamma=0.5, bootstrap=4.0), [3.0, 4.0])
    ts = [Transition.from_rewards(0, 0, [1.0, 1.0], 1, 0.5), Transition.step(1, 0, 2.0, 2, 0.5, truncated=True)]
    np.testing.assert_allclose(discounted_returns(ts, bootstrap=4.0), [1.5 + 0.25 * 4.0, 4.0])
    assert discounted_returns([], gamma=0.9).shape == (0,)
    with pytest.raises(ValueError, match="need gamma"):
        discounted_returns([1.0, 2.0])
    with pytest.raises(ValueError, match="do not pass gamma"):
        discounted_returns(ts, gamma=0.5)


# --------------------------------------------------------------------------- save / load


SAVE_CASES = {
    "mc_1/n": lambda rep: MonteCarlo(rep, first_visit=False),
    "mc_alpha": lambda rep: MonteCarlo(rep, first_visit=True, alpha=0.1, bootstrap_truncated=False),
    "td0": lambda rep: TD0(rep, alpha=0.1),
    "nstep": lambda rep: NStepTD(rep, n=3, alpha=0.1),
    "tdlambda": lambda rep: TDLambda(rep, lam=0.6, alpha=0.1, traces="replacing", online=False),
}


@pytest.mark.parametrize("name", list(SAVE_CASES))
def test_save_load_round_trip_continues_identically(name, tmp_path):
    episodes = mixed_stream(8)
    tabular = name == "mc_1/n"
    make = (lambda: Tabular(21)) if tabular else (lambda: Linear(one_hot(21), 21))
    est = SAVE_CASES[name](make())
    feed(est, episodes[:15])
    path = est.save(tmp_path / "est")
    features = None if tabular else est.representation.features
    loaded = type(est).load(path, features=features)
    assert loaded.config == est.config
    assert np.array_equal(loaded.weights, est.weights)
    assert np.array_equal(load_estimator(path, features=features).weights, est.weights)
    feed(est, episodes[15:])
    feed(loaded, episodes[15:])
    assert np.array_equal(loaded.weights, est.weights)


def test_load_errors(tmp_path):
    lin = TD0(Linear(one_hot(3), 3), alpha=0.1).save(tmp_path / "lin")
    tab = TD0(Tabular(3), alpha=0.1).save(tmp_path / "tab")
    with pytest.raises(ValueError, match="pass features="):
        TD0.load(lin)
    with pytest.raises(ValueError, match="takes no features"):
        TD0.load(tab, features=one_hot(3))
    with pytest.raises(checkpoint.CheckpointError, match="expected a 'estimator.monte_carlo'"):
        MonteCarlo.load(tab)
    bad = checkpoint.save(tmp_path / "bad", "estimator.td0", 1,
                          {"estimator": {"alpha": 0.1}, "representation": {"type": "tabular", "n_states": 3}},
                          {"weights": np.zeros(4)})
    with pytest.raises(checkpoint.CheckpointError, match="has 3 weights, got an array of shape"):
        TD0.load(bad)
    other = checkpoint.save(tmp_path / "skill", "skill.dmp", 1, {})
    with pytest.raises(checkpoint.CheckpointError, match="not a value estimator"):
        load_estimator(other)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, match", [
    (lambda: TD0(Tabular(3), alpha=-0.1), "alpha = -0.1: must be a finite real number > 0"),
    (lambda: TD0(Tabular(3), alpha=0.0), "alpha = .*: must be a finite real number > 0"),
    (lambda: NStepTD(Tabular(3), n=2, alpha=float("nan")), "NStepTDConfig: alpha = nan: must be a finite real number"),
    (lambda: MonteCarlo(Tabular(3), alpha=-1.0), "alpha = .*: must be a finite real number > 0"),
    (lambda: MonteCarlo(Linear(one_hot(3), 3)), r"alpha=None\) need a Tabular"),
    (lambda: TDLambda(Tabular(3), lam=-0.1, alpha=0.1), r"lam must be in \[0, 1\], got -0.1"),
    (lambda: TDLambda(Tabular(3), lam=1.5, alpha=0.1), r"lam must be in \[0, 1\], got 1.5"),
    (lambda: TDLambda(Tabular(3), lam=0.5, alpha=0.1, traces="dutch"),
     "traces must be 'accumulating' or 'replacing', got 'dutch'"),
    (lambda: NStepTD(Tabular(3), n=0, alpha=0.1), "n must be an integer >= 1, got 0"),
    (lambda: NStepTD(Tabular(3), n=2.5, alpha=0.1), "NStepTDConfig: n = 2.5: must be an integer \\(got float\\)"),
    (lambda: Tabular(0), r"Tabular: n_states = 0: must be an integer in \[1, 134217728\]"),
    (lambda: Linear(one_hot(3), 0), r"Linear: n_features = 0: must be an integer in \[1, 134217728\]"),
    (lambda: Linear("features", 3), "features must be a callable"),
    (lambda: TD0(np.zeros(3), alpha=0.1), "representation must be a Tabular or Linear"),
])
def test_bad_arguments_raise_specific_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("obs, match", [
    (1.0, "must be an integer state index, got 1.0 of type float"),
    ("a", "must be an integer state index"),
    (True, "must be an integer state index, got True"),
    (3, r"state index 3 out of range \[0, 3\)"),
    (-1, r"state index -1 out of range"),
])
def test_bad_tabular_observations_raise(obs, match):
    est = TD0(Tabular(3), alpha=0.1)
    with pytest.raises(ObservationError, match=match):
        est.update(Transition.step(obs, 0, 1.0, 0, 0.9))
    with pytest.raises(ObservationError, match=match):
        est.value(obs)


def test_numpy_integer_observations_are_accepted():
    est = TD0(Tabular(3), alpha=1.0)
    est.update(Transition.step(np.int64(2), 0, 1.0, np.array(1), 0.0))
    assert est.value(np.int32(2)) == 1.0


def test_bad_linear_observations_raise():
    est = TD0(Linear(lambda s: np.ones(2), 3), alpha=0.1)
    with pytest.raises(ObservationError, match=r"has shape \(2,\), expected \(3,\)"):
        est.value(0)
    with pytest.raises(ValueError, match="needs the observations"):
        est.values()
    mc = MonteCarlo(Linear(lambda s: np.ones(3), 3), alpha=0.1)
    mc.update(Transition.step({"a": 1}, 0, 1.0, {"a": 2}, 0.9))
    with pytest.raises(ObservationError, match="compares observations as arrays"):
        mc.update(Transition.step([1, 2], 0, 1.0, 0, 0.9, terminated=True))


# --------------------------------------------------------------------------- reproducibility


def test_results_do_not_depend_on_pythonhashseed():
    code = ("from tests.test_values import walk_episodes, feed, CHAIN19; "
            "from options.core.values import TDLambda, MonteCarlo, Tabular; "
            "a = TDLambda(Tabular(21), lam=0.5, alpha=0.1); b = MonteCarlo(Tabular(21)); "
            "eps = walk_episodes(**CHAIN19, n_episodes=20, seed=9); feed(a, eps); feed(b, eps); "
            "print((a.values().tobytes() + b.values().tobytes()).hex())")
    outs = []
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        outs.append(subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                                   capture_output=True, text=True).stdout)
    assert outs[0] == outs[1] and len(outs[0]) > 100
