"""The order abstraction, the exact plan of the abstract SMDP, the rank-posterior learner and the transfer run."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skillworks.tasks.kitchen.order import (OrderStatus, PlacedStatus, TaskView, decode_order_state,
                                            order_high_level_env, order_plan, order_world, plan_policy, rank_policy)
from skillworks.tasks.kitchen.rank_posterior import RankPosterior, order_model_env
from options.smdp import run_decisions
from skillworks.tasks.kitchen.skills import load_skills
from benchmarks.experiments import (kitchen_transfer)
from benchmarks.experiments.kitchen_transfer import (SkillLibrary, TransferConfig, greedy_order_success, run, smoke_config,
                                                     transfer_run)
from worlds.kitchen_tasks import REGIONS, KitchenTask, make_task, target_draws

ROOT = Path(__file__).resolve().parent.parent
SINK, SHELF, BIN = (REGIONS.index(r) for r in ("sink", "shelf", "bin"))
NAMES = [f"{kind} block {i}" for i in range(3) for kind in ("approach", "grasp", "carry", "place")]


def _obs(view, blocks, targets, agent=(6.5, 3.5), held=0.0):
    """A hand-made observation: agent, held flag, dish centres (angle 0), the given targets' centres."""
    dishes = np.concatenate([[x, y, 1.0, 0.0] for x, y in blocks])
    return np.concatenate([[*agent, 0.0, 0.0, held], dishes, view.region_centres[list(targets)].reshape(-1)]
                          ).astype(np.float32)


# ------------------------------------------------------------------ the abstraction
def test_order_status_tells_apart_target_draws_that_need_different_orders():
    view = TaskView(order_world(3, 0))
    order, placed = OrderStatus(view), PlacedStatus(view)
    task = KitchenTask(3, 0, (2, 1, 0))                      # dish 2 the largest, then dish 1
    far = [(5.5, 4.5), (3.5, 2.5), (8.5, 2.5)]
    a, b = (SINK, SINK, BIN), (BIN, SINK, SINK)              # dish 1 before 0; dish 2 before 1
    assert order_plan(task, a)[1][0] == 1 and order_plan(task, b)[1][0] == 0   # the first dish differs
    assert task.violation(0, a, [False] * 3, True) == "order" and task.violation(0, b, [False] * 3, True) is None
    sa, sb = order(_obs(view, far, a)), order(_obs(view, far, b))
    assert isinstance(sa, int) and 0 <= sa < order.n_states and 0 <= sb < order.n_states
    assert sa != sb and placed(_obs(view, far, a)) == placed(_obs(view, far, b))   # PlacedStatus merges them
    assert order.decode(sa) == (0, pytest.approx(np.zeros(3, bool)), a)


def test_order_status_encode_decode_round_trip_and_bad_states():
    view = TaskView(order_world(3, 0))
    status = OrderStatus(view)
    assert status.n_states == 7 * 27 * 8
    rng = np.random.default_rng(0)
    for _ in range(50):
        phase, p, t = int(rng.integers(7)), rng.random(3) < 0.5, tuple(int(x) for x in rng.integers(0, 3, 3))
        s = status.encode(phase, p, t)
        back = status.decode(s)
        assert back[0] == phase and back[1].tolist() == p.tolist() and back[2] == t
    assert sorted({status.encode(ph, p, t) for ph in range(7) for p in itertools.product([0, 1], repeat=3)
                   for t in itertools.product(range(3), repeat=3)}) == list(range(status.n_states))
    with pytest.raises(ValueError, match="state"):
        decode_order_state(status.n_states, 3)
    with pytest.raises(ValueError, match="state"):
        decode_order_state(1.5, 3)
    with pytest.raises(ValueError, match="phase"):
        status.encode(7, [0, 0, 0], [0, 0, 0])


def test_order_status_reads_holding_and_put_away_from_the_observation():
    view = TaskView(order_world(3, 0))
    status = OrderStatus(view)
    sink = view.region_centres[SINK]
    t = (SINK, SHELF, BIN)
    phase, p, targets = status.decode(status(_obs(view, [sink, (5.5, 4.5), (3.5, 2.5)], t)))
    assert phase == 0 and p.tolist() == [True, False, False] and targets == t
    phase, p, _ = status.decode(status(_obs(view, [sink, (5.5, 4.5), (3.5, 2.5)], t, held=1.0)))
    assert phase == 1 + 3 + 0 and p.tolist() == [False, False, False]      # a held dish is not put away


# ------------------------------------------------------------------ the exact solution of the abstract SMDP
@pytest.mark.parametrize("n, d, seed", [(3, 0, 1), (4, 1, 2), (4, 2, 3), (5, 1, 4)])
def test_value_iteration_plan_obeys_the_rules_for_every_target_draw(n, d, seed):
    task = make_task(n, d, seed)
    for targets in target_draws(n):
        v, policy = order_plan(task, targets, gamma=0.9)
        assert v[0] == pytest.approx(0.9 ** (n - 1))          # n placements, reward 1 at the last
        placed, code = np.zeros(n, bool), 0
        while not placed.all():
            j = int(policy[code])
            clear = task.blocker is None or bool(placed[task.blocker]) or j == task.blocker
            assert j >= 0 and task.violation(j, targets, placed, clear) is None
            placed[j] = True
            code |= 1 << j
        assert policy[code] == -1


def test_value_iteration_values_match_enumeration_of_orders():
    task = make_task(4, 0, 5)
    for targets in list(target_draws(4))[:10]:
        v, _ = order_plan(task, targets, gamma=1.0)
        for code in range(16):
            placed = [(code >> i) & 1 == 1 for i in range(4)]
            rest = [i for i in range(4) if not placed[i]]
            ok = False
            for order in itertools.permutations(rest):
                p = list(placed)
                for j in order:
                    if task.violation(j, targets, p, True) is not None:
                        break
                    p[j] = True
                else:
                    ok = True
            # a placed set that broke a rule on the way is unreachable; its value is what the rest allows
            assert v[code] == (1.0 if ok and rest else 0.0)


@pytest.fixture(scope="module")
def skills():
    return load_skills("grip", order_world(3, 2))


def test_the_plan_succeeds_in_the_world_on_a_small_task(skills):
    env, _ = order_high_level_env(skills, 3, 2, 4)
    choose = plan_policy(env, env.env.unwrapped.task)
    results = [run_decisions(env, choose, seed=300 + k) for k in range(4)]
    assert all(r["success"] and not r["truncated"] for r in results)


# ------------------------------------------------------------------ the learner
def test_the_rule_model_counts_only_rule_abiding_episodes_as_successes():
    task = make_task(4, 1, 3)
    env = order_model_env(task)
    for seed in range(5):
        good = run_decisions(env, rank_policy(env, task.rank), seed=seed)
        assert good["success"] and good["return"] > 0 and env.transition.terminated
        assert good["steps"] == 4 * 4                          # approach, grasp, carry, place per dish
        assert run_decisions(env, plan_policy(env, task), seed=seed)["success"]
    wrong = tuple(3 - r for r in task.rank)                    # smallest first: the blocker stays in the doorway
    bad = run_decisions(env, rank_policy(env, wrong), seed=0)
    assert not bad["success"] and bad["return"] == 0 and not bad["truncated"] and env.transition.terminated


@pytest.mark.parametrize("n, d, seed", [(4, 1, 0), (5, 2, 1)])
def test_the_posterior_learns_the_ranks_in_the_rule_model(n, d, seed):
    task = make_task(n, d, seed)
    names = [f"{kind} block {i}" for i in range(n) for kind in ("approach", "grasp", "carry", "place")]
    learner = RankPosterior(n, names, seed=seed)
    assert learner.n_hypotheses == 3 * len(list(itertools.permutations(range(n))))
    before = greedy_order_success(learner, task)
    learner.learn(order_model_env(task), total_episodes=40)
    assert greedy_order_success(learner, task) == pytest.approx(1.0)
    assert before < 1.0
    assert np.mean([s["success"] for s in learner.episode_stats[-10:]]) >= 0.9
    w = learner.posterior()
    truth = [h for h in range(learner.n_hypotheses) if tuple(learner.ranks[h]) == task.rank and
             learner.levels[h] == d]
    assert w[truth[0]] == pytest.approx(w.max())


def test_violations_match_the_task_rules_for_every_hypothesis():
    learner = RankPosterior(3, NAMES)
    rng = np.random.default_rng(1)
    for _ in range(20):
        placed = rng.random(3) < 0.4
        targets = tuple(int(x) for x in rng.integers(0, 3, 3))
        bad = learner.violations(placed, targets)
        for h in range(0, learner.n_hypotheses, 5):
            task = KitchenTask(3, int(learner.levels[h]), tuple(int(r) for r in learner.ranks[h]))
            for j in np.flatnonzero(~placed):
                clear = task.blocker is None or bool(placed[task.blocker]) or j == task.blocker
                assert bad[h, j] == (task.violation(int(j), targets, placed, clear) is not None)


@pytest.mark.parametrize("kwargs, match", [
    ({"n_dishes": 0}, "n_dishes"), ({"n_dishes": 2.0}, "n_dishes"), ({"noise": 0.0}, "noise"),
    ({"noise": 0.6}, "noise"), ({"difficulties": (3,)}, "difficulties"), ({"difficulties": ()}, "difficulties"),
    ({"option_names": NAMES[:-1]}, "option_names"),
])
def test_bad_learner_arguments_name_the_parameter(kwargs, match):
    args = {"n_dishes": 3, "option_names": NAMES} | kwargs
    with pytest.raises(ValueError, match=match):
        RankPosterior(**args)


def test_the_rule_model_refuses_bad_arguments():
    with pytest.raises(TypeError, match="task"):
        order_model_env((3, 0, 0))
    with pytest.raises(ValueError, match="max_episode_steps"):
        order_model_env(make_task(3, 0, 0), max_episode_steps=0)


def test_order_plan_refuses_bad_targets():
    with pytest.raises(ValueError, match="targets"):
        order_plan(make_task(3, 0, 0), (0, 1))
    with pytest.raises(ValueError, match="targets"):
        order_plan(make_task(3, 0, 0), (0, 1, 3))


# ------------------------------------------------------------------ the transfer run
def test_transfer_loads_the_skills_once_and_learns(monkeypatch):
    calls = []
    real = kitchen_transfer.load_skills
    monkeypatch.setattr(kitchen_transfer, "load_skills", lambda *a, **k: calls.append(a) or real(*a, **k))
    library = SkillLibrary()
    res = run(smoke_config(tasks=((3, 2, 7), (4, 1, 8)), seeds=1, episodes=3), library, progress=False)
    assert len(calls) == 1 and res["library_loads"] == 1 and library.skill_steps == res["skill_steps"] > 0
    assert len(res["runs"]) == 2
    for r in res["runs"]:
        assert len(r["curve"]) == 3 and all(0.0 <= c <= 1.0 for c in r["curve"])
        assert r["episodes_to"] is None or (all(c >= 0.9 for c in r["curve"][r["episodes_to"] - 1:]))
    assert res["pipeline_steps"][0] > res["skill_steps"]


_PROBE = ("import json; from benchmarks.experiments.kitchen_transfer import SkillLibrary, smoke_config, "
          "transfer_run; r = transfer_run((smoke_config(episodes=2, heldout_episodes=1), 0, 3, "
          "SkillLibrary().params)); print(json.dumps([r['curve'], r['learn_steps'], r['heldout']]))")


def test_a_seed_reproduces_a_run_in_a_new_process():
    r = transfer_run((smoke_config(episodes=2, heldout_episodes=1), 0, 3, SkillLibrary().params))
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True, cwd=ROOT)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [r["curve"], r["learn_steps"], r["heldout"]]


@pytest.mark.parametrize("kwargs, match", [
    ({"seeds": 0}, "seeds"), ({"episodes": 1.5}, "episodes"), ({"tasks": ()}, "tasks"),
    ({"tasks": ((7, 0, 0),)}, "n_dishes"), ({"tasks": ((3, 0),)}, "tasks"), ({"threshold": 0.0}, "threshold"),
    ({"flat_tasks": 9}, "flat_tasks"), ({"flat_steps": {"ppo": 0}}, "flat_steps"),
])
def test_bad_transfer_config_names_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TransferConfig(**kwargs)
