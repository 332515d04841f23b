"""Policy gradients: the REINFORCE estimator against the analytic gradient, GAE by hand, the learner protocol
(budgets, callbacks, masks, statistics), save/load with identical continued learning, seeds."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from options.core.checkpoint import CheckpointError
from options.core.transition import Transition
from options.core.values import TD0, Linear, MonteCarlo, Tabular
from skills.gradients import PPO, ActorCritic, Reinforce, TorchCritic
from skills.policies import GaussianPolicy, MLPPolicy

from conftest import BANDIT_REWARDS, Bandit, ConstantBaseline


def policy_gradient_of(learner, policy):
    """Σ_a π(a) · ∇(−loss of the one-step episode with action a), i.e. E[REINFORCE gradient], and ∇J exactly."""
    obs = torch.ones(1, 1, dtype=torch.float64)
    probs = torch.softmax(policy.logits(obs)[0], -1).detach().numpy()
    expected = np.zeros(policy.n_params)
    for a in range(3):
        ep = [Transition.step(np.ones(1), a, BANDIT_REWARDS[a], np.ones(1), 0.99, terminated=True)]
        for p in policy.parameters():
            p.grad = None
        (-learner.loss([ep])).backward()
        g = torch.nn.utils.parameters_to_vector([p.grad for p in policy.parameters()]).numpy()
        expected += probs[a] * g
    for p in policy.parameters():
        p.grad = None
    J = (torch.softmax(policy.logits(obs)[0], -1) * torch.as_tensor(BANDIT_REWARDS)).sum()
    J.backward()
    exact = torch.nn.utils.parameters_to_vector([p.grad for p in policy.parameters()]).numpy()
    return expected, exact


@pytest.mark.parametrize("baseline", [None, ConstantBaseline(0.7)])
def test_reinforce_expectation_equals_the_analytic_gradient(baseline):
    policy = MLPPolicy(1, 3, hidden=(4,), seed=2)
    learner = Reinforce(Bandit(), policy, baseline=baseline, seed=0)
    expected, exact = policy_gradient_of(learner, policy)
    assert np.allclose(expected, exact, atol=1e-12) and np.linalg.norm(exact) > 1e-3


def test_reinforce_sampled_gradient_mean_approaches_the_analytic_gradient():
    policy = MLPPolicy(1, 3, hidden=(), seed=1)
    learner = Reinforce(Bandit(), policy, seed=3)
    grads = []
    for _ in range(1500):
        a, _ = learner.predict(np.ones(1), deterministic=False)       # sampled with the policy's generator
        ep = [Transition.step(np.ones(1), a, BANDIT_REWARDS[a], np.ones(1), 0.99, terminated=True)]
        for p in policy.parameters():
            p.grad = None
        (-learner.loss([ep])).backward()
        grads.append(torch.nn.utils.parameters_to_vector([p.grad for p in policy.parameters()]).numpy().copy())
    _, exact = policy_gradient_of(learner, policy)
    g = np.array(grads)
    assert np.all(np.abs(g.mean(0) - exact) < 4 * g.std(0) / np.sqrt(len(g)) + 1e-12)


def test_reinforce_with_the_shared_monte_carlo_baseline_learns_the_bandit():
    baseline = MonteCarlo(Tabular(1), alpha=0.1)
    learner = Reinforce(Bandit(), MLPPolicy(1, 3, hidden=(), seed=0), lr=0.1, optimizer="sgd", seed=0,
                        baseline=_IndexedBaseline(baseline))
    learner.learn(Bandit(), total_episodes=300)
    assert learner.predict(np.ones(1), deterministic=True)[0] == 0
    assert learner.num_episodes == 300 and all(s["success"] and s["steps"] == 1 for s in learner.episode_stats)
    assert baseline.value(0) > 0.5


class _IndexedBaseline:
    """Adapter: the bandit's single state is Tabular state 0."""

    def __init__(self, est):
        self.est = est

    def value(self, obs):
        return self.est.value(0)

    def update(self, t):
        self.est.update(Transition(0, t.action, t.reward, 0, t.discount, t.terminated, t.truncated))


def test_gae_by_hand():
    r = np.array([1.0, 0.0, 2.0])
    v = np.array([0.5, 0.2, 0.1])
    nv = np.array([0.2, 0.1, 9.0])
    d = np.array([0.9, 0.9, 0.0])        # last step terminated
    ends = np.array([False, False, True])
    adv = PPO.gae(r, v, nv, d, ends, lam=0.5)
    d2 = 2.0 - 0.1
    d1 = 0.0 + 0.9 * 0.1 - 0.2 + 0.9 * 0.5 * d2
    d0 = 1.0 + 0.9 * 0.2 - 0.5 + 0.9 * 0.5 * d1
    assert np.allclose(adv, [d0, d1, d2])
    # λ = 1 and V = 0: advantages are the discounted returns
    assert np.allclose(PPO.gae(r, np.zeros(3), np.zeros(3), d, ends, 1.0), [1 + 0.81 * 2, 0.9 * 2, 2])


PPO_SMALL = {"n_steps": 64, "batch_size": 32, "n_epochs": 2}


def cartpole_learner(cls, seed=0, **kwargs):
    env = gym.make("CartPole-v1")
    kwargs = {**(PPO_SMALL if cls is PPO else {}), **kwargs}
    return env, cls(env, MLPPolicy(4, 2, hidden=(8,), seed=seed), seed=seed, **kwargs)


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_save_load_gives_identical_actions(cls, tmp_path):
    env, learner = cartpole_learner(cls)
    learner.learn(env, total_episodes=3) if cls is not PPO else learner.learn(env, total_steps=128)
    path = learner.save(tmp_path / "pg")
    other = cls.load(path, env=env)
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, (20, 4))
    assert [learner.predict(o, deterministic=True)[0] for o in obs] == \
        [other.predict(o, deterministic=True)[0] for o in obs]
    assert [learner.predict(o, deterministic=False)[0] for o in obs] == \
        [other.predict(o, deterministic=False)[0] for o in obs]
    assert np.array_equal(learner.policy.get_params(), other.policy.get_params())
    assert other.episode_stats == learner.episode_stats and other.num_timesteps == learner.num_timesteps


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_save_load_continues_learning_identically(cls, tmp_path):
    env, learner = cartpole_learner(cls, seed=3, **({"n_steps": 40} if cls is PPO else {}))
    learner.learn(env, total_steps=70)                      # PPO: the last rollout (30 steps) is cut short
    path = learner.save(tmp_path / "pg")
    env_copy = copy.deepcopy(env)
    other = cls.load(path, env=env_copy)
    n = len(learner.episode_stats)
    learner.learn(env, total_steps=150)
    other.learn(env_copy, total_steps=150)
    assert len(learner.episode_stats) > n + 2
    assert other.episode_stats == learner.episode_stats
    assert np.array_equal(learner.policy.get_params(), other.policy.get_params())
    if cls is not Reinforce:
        assert all(torch.equal(a, b) for a, b in zip(learner.critic.net.parameters(), other.critic.net.parameters()))


@pytest.mark.parametrize("baseline", ["torch", "td0_linear", "monte_carlo"])
def test_reinforce_baselines_are_saved_and_continue_identically(baseline, tmp_path):
    features = lambda obs: np.asarray(obs, dtype=float)  # noqa: E731
    make = {"torch": lambda: TorchCritic(4, (8,), seed=0),
            "td0_linear": lambda: TD0(Linear(features, 4), alpha=0.01),
            "monte_carlo": lambda: MonteCarlo(Linear(features, 4), alpha=0.01, first_visit=False)}[baseline]
    env, learner = cartpole_learner(Reinforce, seed=1, baseline=make())
    learner.learn(env, total_episodes=3)
    path = learner.save(tmp_path / "pg")
    env_copy = copy.deepcopy(env)
    other = Reinforce.load(path, env=env_copy, features=features)
    assert type(other.baseline) is type(learner.baseline)
    learner.learn(env, total_episodes=4)
    other.learn(env_copy, total_episodes=4)
    assert other.episode_stats == learner.episode_stats
    assert np.array_equal(learner.policy.get_params(), other.policy.get_params())
    obs = np.full(4, 0.1)
    assert learner.baseline.value(obs) == other.baseline.value(obs)


def test_a_baseline_that_is_code_must_be_passed_again(tmp_path):
    env, learner = cartpole_learner(Reinforce, baseline=ConstantBaseline(0.5))
    path = learner.save(tmp_path / "pg")
    with pytest.raises(CheckpointError, match="baseline="):
        Reinforce.load(path, env=env)
    assert Reinforce.load(path, env=env, baseline=ConstantBaseline(0.5)).baseline.b == 0.5


def test_checkpoints_keep_their_kinds_at_version_2(tmp_path):
    from options.core import checkpoint
    for cls, kind in ((Reinforce, "pg.reinforce"), (ActorCritic, "pg.actor_critic"), (PPO, "pg.ppo")):
        _, learner = cartpole_learner(cls)
        meta, _ = checkpoint.load(learner.save(tmp_path / kind))
        assert (meta["kind"], meta["version"]) == (kind, 2)
    with pytest.raises(CheckpointError):
        PPO.load(tmp_path / "pg.reinforce.npz", env=None)


def test_same_seed_same_learning():
    runs = []
    for _ in range(2):
        env, learner = cartpole_learner(Reinforce, seed=5)
        learner.learn(env, total_episodes=5)
        runs.append((learner.episode_stats, learner.policy.get_params()))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])


def test_gaussian_policy_actor_critic_runs_on_a_continuous_task():
    env = gym.make("MountainCarContinuous-v0", max_episode_steps=50)
    learner = ActorCritic(env, GaussianPolicy(2, 1, hidden=(), seed=0), seed=0).learn(env, total_episodes=2)
    assert [s["steps"] for s in learner.episode_stats] == [50, 50]
    assert all(s["truncated"] and not s["success"] for s in learner.episode_stats)
    a, state = learner.predict(np.zeros(2), deterministic=True)
    assert a.shape == (1,) and state is None
    with pytest.raises(ValueError, match="continuous actions"):
        learner.predict(np.zeros(2), action_masks=np.array([True]), deterministic=True)


# ---------------------------------------------------------------------- the learner protocol
@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_callback_false_stops_after_exactly_that_episode(cls):
    env, learner = cartpole_learner(cls, **({"n_steps": 200} if cls is PPO else {}))
    seen = []

    def callback(stats):
        seen.append(stats)
        return False if len(seen) == 3 else None

    learner.learn(env, total_episodes=10, callback=callback)
    assert len(seen) == 3 and learner.num_episodes == 3 and learner.episode_stats == seen
    assert learner.num_timesteps == sum(s["steps"] for s in seen)


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_truthy_callback_results_do_not_stop(cls):
    env, learner = cartpole_learner(cls)
    answers = iter([True, 1, "stop", 0, None, True])
    learner.learn(env, total_episodes=6, callback=lambda stats: next(answers))
    assert learner.num_episodes == 6


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_step_budget_is_exact_and_cuts_the_last_episode(cls):
    env, learner = cartpole_learner(cls, **({"n_steps": 16} if cls is PPO else {}))
    learner.learn(env, total_steps=45)
    stats = list(learner.episode_stats)
    assert learner.num_timesteps == 45 == sum(s["steps"] for s in stats)
    assert stats[-1]["truncated"] and not stats[-1]["success"]
    assert all(s["success"] and not s["truncated"] for s in stats[:-1])       # CartPole episodes end by falling
    assert all(s["decisions"] == s["steps"] for s in stats)
    assert stats[0]["return"] == pytest.approx(sum(0.99 ** t for t in range(stats[0]["steps"])))
    assert all(s["reward_sum"] == s["steps"] for s in stats)                   # CartPole: reward 1 per step
    # a second call starts a fresh episode (PPO carries no half-episode) and spends its own budget
    learner.learn(env, total_steps=30)
    assert learner.num_timesteps == 75 == sum(s["steps"] for s in learner.episode_stats)
    assert learner.episode_stats[-1]["truncated"] or learner.episode_stats[-1]["success"]


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_both_budgets_stop_at_whichever_comes_first(cls):
    env, learner = cartpole_learner(cls)
    learner.learn(env, total_steps=10_000, total_episodes=2)
    assert learner.num_episodes == 2
    env, learner = cartpole_learner(cls)
    learner.learn(env, total_steps=5, total_episodes=100)
    assert learner.num_timesteps == 5 and learner.num_episodes == 1


class ResetSpy(gym.Wrapper):
    """Records the seed of every reset."""

    def __init__(self, env):
        super().__init__(env)
        self.resets = []

    def reset(self, *, seed=None, options=None):
        self.resets.append(seed)
        return self.env.reset(seed=seed, options=options)


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_every_episode_and_every_learn_call_starts_with_a_reset(cls):
    """The learner's seed for its first episode, ``None`` after; PPO carries no half-episode across calls."""
    env = ResetSpy(gym.make("CartPole-v1"))
    learner = cls(env, MLPPolicy(4, 2, hidden=(8,), seed=0), seed=7, **({"n_steps": 16} if cls is PPO else {}))
    learner.learn(env, total_steps=45)
    other = ResetSpy(copy.deepcopy(env.env))                 # learn's env replaces the constructor's
    learner.learn(other, total_steps=30)
    assert env.resets == [7] + [None] * (len(env.resets) - 1)
    assert other.resets == [None] * len(other.resets)
    assert len(env.resets) + len(other.resets) == learner.num_episodes


@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_predict_respects_a_mask(cls):
    _, learner = cartpole_learner(cls)
    obs = np.random.default_rng(1).uniform(-0.2, 0.2, (30, 4))
    for allowed in (0, 1):
        mask = np.arange(2) == allowed
        assert {learner.predict(o, action_masks=mask, deterministic=True)[0] for o in obs} == {allowed}
        assert {learner.predict(o, action_masks=mask, deterministic=False)[0] for o in obs} == {allowed}
    both = np.ones(2, dtype=bool)
    assert [learner.predict(o, action_masks=both, deterministic=True)[0] for o in obs] == \
        [learner.predict(o, deterministic=True)[0] for o in obs]
    with pytest.raises(ValueError, match="allows no action"):
        learner.predict(obs[0], action_masks=np.zeros(2, dtype=bool), deterministic=True)
    with pytest.raises(ValueError, match="shape"):
        learner.predict(obs[0], action_masks=np.ones(3, dtype=bool), deterministic=True)


def test_a_masked_sample_is_the_policy_renormalised_over_the_allowed_actions():
    policy = MLPPolicy(1, 3, hidden=(4,), seed=2)
    learner = Reinforce(Bandit(), policy, seed=0)
    probs = torch.softmax(policy.logits(torch.ones(1, 1, dtype=torch.float64))[0], -1).detach().numpy()
    mask = np.array([True, False, True])
    draws = np.array([learner.predict(np.ones(1), action_masks=mask, deterministic=False)[0] for _ in range(4000)])
    p0 = probs[0] / (probs[0] + probs[2])
    assert set(draws) <= {0, 2}
    assert abs(np.mean(draws == 0) - p0) < 4 * np.sqrt(p0 * (1 - p0) / len(draws))
    assert learner.predict(np.ones(1), action_masks=mask, deterministic=True)[0] == (0 if probs[0] >= probs[2] else 2)


@pytest.mark.parametrize("budget", [{}, {"total_steps": 0}, {"total_episodes": -1}, {"total_steps": 1.5},
                                    {"total_episodes": True}, {"total_steps": None, "total_episodes": None},
                                    {"total_steps": 10, "total_episodes": 0}])
@pytest.mark.parametrize("cls", [Reinforce, ActorCritic, PPO])
def test_bad_budgets_raise(cls, budget):
    env, learner = cartpole_learner(cls)
    with pytest.raises(ValueError):
        learner.learn(env, **budget)
    assert learner.num_timesteps == 0


def test_bad_arguments():
    with pytest.raises(ValueError, match="TorchPolicy"):
        Reinforce(Bandit(), object())
    with pytest.raises(ValueError, match="total_steps or total_episodes"):
        Reinforce(Bandit(), MLPPolicy(1, 3)).learn(Bandit())
    with pytest.raises(ValueError, match="optimizer"):
        Reinforce(Bandit(), MLPPolicy(1, 3), optimizer="rmsprop")
    with pytest.raises(ValueError, match="gamma"):
        ActorCritic(Bandit(), MLPPolicy(1, 3), gamma=1.5)
    with pytest.raises(ValueError, match="TorchCritic"):
        PPO(Bandit(), MLPPolicy(1, 3), critic=ConstantBaseline(0.0))


@pytest.mark.slow
def test_cartpole_reinforce_reaches_500_steps():
    """The course's CartPole run (skillworks/experiments/course.py): a (32,) MLP reaches a 500-step episode within 600."""
    env = gym.make("CartPole-v1")
    learner = Reinforce(env, MLPPolicy(4, 2, hidden=(32,), seed=0), gamma=0.99, lr=1e-2,
                        normalize_advantages=True, seed=0)
    learner.learn(env, total_episodes=600, callback=lambda stats: stats["steps"] < 500)
    assert learner.episode_stats[-1]["steps"] >= 500 and learner.episode_stats[-1]["truncated"]
