"""Tabular learners over many runs at once (options.batched_learners): updates by hand on a corridor, the
per-seed learners' numbers run for run, copies of one seed, the hallway replication's recorded curves, bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from options.batched_learners import BatchedConfig, TabularRun, learn_runs, learn_seeds
from options.env import OptionsEnv
from options.execution import RunawayOptionError
from options.intra import IntraOptionQLearning
from options.learners import SARSA, QLearning
from options.option import TabularOption
from skillworks.tasks.hallway.experiment import GOALS, HallwayConfig, learning_runs, make_options, run
from worlds.grid import GridWorld
from worlds.layout import Layout
from worlds.layouts import START

CORRIDOR = Layout.from_string("""
######
#S..G#
######
""")
ALPHA, GAMMA = 0.5, 0.9


def corridor(**kw) -> GridWorld:
    return GridWorld(CORRIDOR, start="S", goal="G", slip=kw.pop("slip", 0.0), **kw)


def right() -> TabularOption:
    return TabularOption.primitive(3, 4, "right")


def walk() -> TabularOption:
    """Right until the goal: β = 0 on the corridor, 1 at the goal."""
    return TabularOption("walk", np.array([True, True, True, False]), np.full(4, 3), np.array([0.0, 0, 0, 1]))


def chain_by_hand(episodes: int) -> np.ndarray:
    """Q(s) of one-step Q-learning on the corridor S → 1 → 2 → G (reward 1 on entering G), scalar updates."""
    q = np.zeros(4)
    for _ in range(episodes):
        for s in range(3):
            target = 1.0 if s == 2 else GAMMA * q[s + 1]
            q[s] += ALPHA * (target - q[s])
    return q


@pytest.mark.parametrize("learner", ["q-learning", "sarsa"])
def test_one_step_updates_are_the_scalar_updates_by_hand(learner):
    config = BatchedConfig(learner=learner, episodes=5, gamma=GAMMA, alpha=ALPHA)
    res = learn_seeds(corridor(), [right()], 3, config)
    assert res.steps.tolist() == [[3] * 5] * 3
    assert np.allclose(chain_by_hand(2)[:3], [0.0, GAMMA * ALPHA ** 2, ALPHA * (2 - ALPHA)])   # closed form
    for q in res.q:
        np.testing.assert_array_equal(q[:, 0], chain_by_hand(5))


def test_a_multi_step_option_gets_the_smdp_update():
    """Q_E(S, walk) = γ² (1 − (1 − α)^E): reward 1 after k = 3 steps, discounted γ^(k−1); γ^k = 0 (terminated)."""
    res = learn_seeds(corridor(), [walk()], 2, BatchedConfig(episodes=4, gamma=GAMMA, alpha=ALPHA))
    assert res.steps.tolist() == [[3] * 4] * 2
    assert res.q[0][0, 0] == pytest.approx(GAMMA ** 2 * (1 - (1 - ALPHA) ** 4), rel=1e-15)
    assert res.q[0][1:, 0].tolist() == [0.0, 0.0, 0.0]                 # SMDP learning updates the start only


def test_intra_option_learning_updates_the_option_at_every_step():
    """β = 0 inside the corridor, so U(s', walk) = Q(s', walk): the one-step chain, for the running option."""
    config = BatchedConfig(learner="intra-option", episodes=5, gamma=GAMMA, alpha=ALPHA)
    res = learn_seeds(corridor(), [walk()], 1, config)
    np.testing.assert_array_equal(res.q[0][:, 0], chain_by_hand(5))


def test_copies_of_one_seed_give_identical_rows():
    world = GridWorld(goal=GOALS["G2"], start=START)
    res = learn_seeds(world, make_options("A+H", world.n_cells), [7, 7, 7, 7], BatchedConfig(episodes=30))
    assert all(row.tolist() == res.steps[0].tolist() for row in res.steps)
    assert all(np.array_equal(q, res.q[0]) for q in res.q)
    other = learn_seeds(world, make_options("A+H", world.n_cells), [8], BatchedConfig(episodes=30))
    assert other.steps[0].tolist() != res.steps[0].tolist()


def per_seed(learner: str, world: GridWorld, options, seed: int, episodes: int, max_steps: int | None):
    """The per-run path: the learner of options.learners / options.intra on an OptionsEnv."""
    env = OptionsEnv(world, options, GAMMA, max_steps=max_steps)
    if learner == "intra-option":
        agent = IntraOptionQLearning(options, 4, alpha=0.125, epsilon=0.1, seed=seed)
    else:
        agent = {"q-learning": QLearning, "sarsa": SARSA}[learner](world.n_cells, len(options), alpha=0.125,
                                                                   epsilon=0.1, seed=seed)
    agent.learn(env, total_episodes=episodes)
    return [h["steps"] for h in agent.episode_stats], agent.q


@pytest.mark.parametrize("learner", ["q-learning", "sarsa", "intra-option"])
def test_every_run_equals_the_per_seed_learner(learner):
    cells = [("G1", "A", 0), ("G2", "H", 1), ("G1", "A+H", 2), ("G2", "A+H", 3), ("G1", "H", 4)]
    runs = []
    for goal, option_set, seed in cells:
        world = GridWorld(goal=GOALS[goal], start=START)
        runs.append(TabularRun(world, make_options(option_set, world.n_cells), seed))
    config = BatchedConfig(learner=learner, episodes=25, gamma=GAMMA)
    res = learn_runs(runs, config)
    for r, steps, q in zip(runs, res.steps, res.q):
        want_steps, want_q = per_seed(learner, r.world, r.options, r.seed, 25, None)
        assert steps.tolist() == want_steps
        np.testing.assert_array_equal(q, want_q)


@pytest.mark.parametrize("learner", ["q-learning", "sarsa"])
def test_stochastic_terminations_time_limits_and_truncation_match_the_per_seed_learner(learner):
    world = GridWorld(goal=GOALS["G2"], start=START)
    options = [TabularOption(f"{h.name} (β 0.2)", h.init, h.actions, np.where(h.beta < 1, 0.2, 1.0), time_limit=6)
               for h in make_options("H", world.n_cells)] + make_options("A", world.n_cells)
    res = learn_seeds(world, options, 3, BatchedConfig(learner=learner, episodes=30, gamma=GAMMA, max_steps=60))
    assert (res.steps == 60).any()                                       # some episodes were truncated
    for seed in range(3):
        want_steps, want_q = per_seed(learner, world, options, seed, 30, 60)
        assert res.steps[seed].tolist() == want_steps
        np.testing.assert_array_equal(res.q[seed], want_q)


@pytest.mark.parametrize("copies, epsilon", [(3, 0.1), (1, 0.0)])
def test_more_than_sixteen_options_and_no_exploration_match_the_per_seed_learner(copies, epsilon):
    """20 options take the selection path without bit-set tables; ε = 0 draws only for greedy ties."""
    world = GridWorld(goal=GOALS["G1"], start=START)
    options = make_options("A+H", world.n_cells) + make_options("A", world.n_cells) * (copies - 1)
    res = learn_seeds(world, options, 2, BatchedConfig(episodes=15, epsilon=epsilon, gamma=GAMMA, max_steps=3000))
    for seed in range(2):
        agent = QLearning(world.n_cells, len(options), epsilon=epsilon, seed=seed)
        agent.learn(OptionsEnv(world, options, GAMMA, max_steps=3000), total_episodes=15)
        assert res.steps[seed].tolist() == [h["steps"] for h in agent.episode_stats]
        np.testing.assert_array_equal(res.q[seed], agent.q)


def test_the_vectorised_hallway_path_gives_the_recorded_curves():
    recorded = json.loads((Path(__file__).parent / "data" / "hallway_curves.json").read_text())["curves"]
    for learner in ("q-learning", "sarsa"):
        keys = [k for k in recorded if k.startswith(learner + "|")]
        jobs = [(g, o, int(s)) for _, g, o, s in (k.split("|") for k in keys)]
        got = learning_runs(HallwayConfig(learner=learner, episodes=150), jobs)
        assert len(keys) == 12
        for key, steps in zip(keys, got):
            assert steps.tolist() == recorded[key], key


def test_hallway_run_writes_the_same_metrics_either_way(tmp_path):
    base = dict(seeds=2, episodes=12, workers=1, planning=False, plots=False, goals=("G1", "G2"))
    out = []
    for vectorised in (True, False):
        run(HallwayConfig(vectorised=vectorised, **base), tmp_path / str(vectorised), progress=False,
            tensorboard=False)
        out.append((tmp_path / str(vectorised) / "metrics.csv").read_bytes())
    assert out[0] == out[1]


def test_an_option_that_never_terminates_is_stopped():
    stuck = TabularOption("left forever", np.array([True, True, True, False]), np.full(4, 2), np.zeros(4))
    with pytest.raises(RunawayOptionError, match="ran .* primitive steps without terminating"):
        learn_seeds(corridor(), [stuck], 1, BatchedConfig(episodes=1))


def test_bad_input_is_refused():
    world, good = corridor(), [right()]
    with pytest.raises(ValueError, match=r"has tables of shape \(5,\), the world has 4 states"):
        learn_seeds(world, [TabularOption.primitive(3, 5)], 1)
    with pytest.raises(ValueError, match="stochastic policy"):
        learn_seeds(world, [TabularOption("p", np.ones(4, bool), np.full((4, 4), 0.25), np.ones(4))], 1)
    with pytest.raises(ValueError, match="has no action 0..3 in state 1"):
        learn_seeds(world, [TabularOption("gap", np.ones(4, bool), np.array([3, -1, 3, 3]), np.ones(4))], 1)
    with pytest.raises(ValueError, match="no option may start in state 2"):
        learn_seeds(world, [TabularOption("part", np.array([True, True, False, False]), np.full(4, 3), np.ones(4))],
                    1)
    with pytest.raises(TypeError, match="not a TabularOption"):
        learn_seeds(world, [object()], 1)
    for seeds in (0, -2):
        with pytest.raises(ValueError, match=f"seeds must be a positive number of seeds, got {seeds}"):
            learn_seeds(world, good, seeds)
    with pytest.raises(ValueError, match=r"runs\[0\].seed = -1: must be an integer ≥ 0"):
        learn_seeds(world, good, [-1])
    with pytest.raises(ValueError, match="runs is empty"):
        learn_runs([])
    with pytest.raises(ValueError, match="fixed start cell"):
        learn_seeds(GridWorld(CORRIDOR, start=None, goal="G"), good, 1)
    for alpha in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match=rf"alpha must lie in \(0, 1\], got {alpha}"):
            BatchedConfig(alpha=alpha)
    with pytest.raises(ValueError, match=r"epsilon must lie in \[0, 1\], got 2"):
        BatchedConfig(epsilon=2)
    with pytest.raises(ValueError, match=r"BatchedConfig: alpha = True: must be a finite real number \(got bool\)"):
        BatchedConfig(alpha=True)
    with pytest.raises(ValueError, match="BatchedConfig: initial = nan: must be a finite real number"):
        BatchedConfig(initial=float("nan"))
    with pytest.raises(ValueError, match="learner must be one of"):
        BatchedConfig(learner="dqn")
    with pytest.raises(ValueError, match="episodes = 0: must be an integer ≥ 1"):
        BatchedConfig(episodes=0)
    with pytest.raises(ValueError, match="gamma = .*: must be a finite real number in"):
        BatchedConfig(gamma=1.5)
    with pytest.raises(ValueError, match="the vectorised path runs q-learning and sarsa"):
        learning_runs(HallwayConfig(learner="policy-gradient"), [("G1", "H", 0)])
