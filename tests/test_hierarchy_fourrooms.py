"""The hierarchy on the pymunk four rooms: shipped skills as options, their subgoals, the training simulator."""

from __future__ import annotations

import re

import numpy as np
import pytest

from options.execution import run_option
from options.option import InitiationError
from options.regions import hallway_regions
from skillworks.tasks.hallway.skills import load_hallway_skills
from skills.velocity import velocity_skill
from skillworks.tasks.hallway.continuous import ContinuousConfig, learn_and_evaluate, make_options
from skillworks.tasks.hallway.skill_training import (DiskBatch, option_geometry, population_policy, rollout_batch,
                                                     sample_starts, train_skill)
from worlds.four_rooms import FourRoomsEnv
from worlds.layouts import FOUR_ROOMS as L
from worlds.physics import cell_center

KINDS = ("dmp", "stable_linear")


@pytest.fixture(scope="module", params=KINDS)
def shipped(request):
    skills, meta = load_hallway_skills(request.param)
    return request.param, skills, meta


def test_shipped_skills_reach_their_hallway_from_held_out_starts_in_the_env(shipped):
    """Fresh start states (a generator no training used), placed in FourRoomsEnv itself, moving.

    The env's goal is moved to the corner cell (1, 1), away from every hallway path, so that the
    episode cannot end inside an option (G1 is a hallway: a start there would end at once).
    """
    kind, skills, meta = shipped
    options = make_options(skills)
    env = FourRoomsEnv(goal=(1, 1), max_episode_steps=500)
    rng = np.random.default_rng(7)
    hits = tries = 0
    for i, (room, target, _, _) in enumerate(hallway_regions(L)):
        doors = [h for h in L.hallways if room in L.hallway_rooms[h]]
        P, V = sample_starts(L, room, doors, target, 5, rng)
        for p, v in zip(P, V):
            if env.cell_of(p) == (1, 1):
                continue
            obs, _ = env.reset(seed=0, options={"position": tuple(p), "velocity": tuple(v)})
            res = run_option(env, obs, options[i], 0.99, rng)
            tries += 1
            hits += env.cell_of(res.next_obs[:2]) == target
    rate = hits / tries
    print(f"{kind}: {hits}/{tries} = {rate:.3f} of held-out starts reach the option's hallway")
    assert rate >= 0.95 and tries >= 35
    assert min(s["heldout_success"] for s in meta["skills"]) >= 0.9       # the measured rates that were shipped
    assert meta["training_steps"] > 0


def test_termination_fires_at_the_subgoal():
    skills, _ = load_hallway_skills("dmp")
    options = make_options(skills)
    env = FourRoomsEnv()
    room, target, init, term = hallway_regions(L)[0]
    obs, _ = env.reset(seed=0, options={"start": (1, 1)})
    res = run_option(env, obs, options[0], 0.99, np.random.default_rng(0))
    t = res.transition
    assert env.cell_of(t.next_obs[:2]) == target and not t.truncated
    assert options[0].termination(t.next_obs) == 1.0
    assert all(options[0].termination(s.obs) == 0.0 for s in res.trace[1:])    # not earlier
    assert t.k < options[0].time_limit and np.isclose(t.discount, 0.99 ** t.k)


def test_options_refuse_to_start_outside_their_initiation_set():
    skills, _ = load_hallway_skills("dmp")
    options = make_options(skills)
    env = FourRoomsEnv()
    obs, _ = env.reset(seed=0, options={"start": (9, 9)})          # room 3
    for o, (room, *_rest) in zip(options, hallway_regions(L)):
        if room == 3:
            assert o.initiation(obs)
        else:
            with pytest.raises(InitiationError, match=re.escape(f"option '{o.name}' cannot start")):
                run_option(env, obs, o, 0.99, np.random.default_rng(0))


def test_training_simulator_is_the_env_and_the_population_policy_is_the_skill():
    """One disk of DiskBatch follows FourRoomsEnv exactly; the batched DMP commands equal the wrapped skill's."""
    skills, _ = load_hallway_skills("dmp")
    skill = skills[1]
    env = FourRoomsEnv()
    obs, _ = env.reset(seed=0, options={"start": (2, 4)})
    P0, V0 = obs[None, :2].astype(float), np.zeros((1, 2))
    policy = population_policy(skill, skill.get_params()[None], P0, V0, 30)
    actor = velocity_skill(skill)
    actor.reset(obs)
    batch = DiskBatch(L, P0, V0)
    for k in range(30):
        p, v = batch.state()
        a_batch = policy(k, p, v)[0]
        a_env = actor.act(obs)
        assert np.allclose(np.asarray(a_env, float), np.clip(a_batch / max(1.0, np.linalg.norm(a_batch)), -1, 1),
                           atol=1e-5)
        batch.step(a_batch[None])
        obs, *_ = env.step(a_env)
        assert np.allclose(batch.state()[0][0], obs[:2], atol=1e-4)


def test_rollout_batch_stops_disks_at_their_subgoal():
    room, target, doors, hit, away = option_geometry(L, 0)
    rng = np.random.default_rng(0)
    P0, V0 = sample_starts(L, room, doors, target, 6, rng)
    gx, gy = cell_center(L, target)

    def straight(k, P, V):
        return np.array([gx, gy]) - P

    success, steps, total = rollout_batch(L, straight, P0, V0, hit, away, 60)
    assert success.all() and total == steps.sum() and steps.max() < 60


@pytest.mark.parametrize("kind", KINDS)
def test_training_a_skill_records_its_steps_and_is_reproducible(kind):
    config = ContinuousConfig(es_generations=1, es_popsize=4, train_starts=3)
    skill, rec = train_skill(L, kind, 3, config, np.random.default_rng(0))
    again, rec2 = train_skill(L, kind, 3, config, np.random.default_rng(0))
    assert np.array_equal(skill.get_params(), again.get_params()) and rec == rec2
    assert rec["training_steps"] > 0 and rec["fitness_final"] >= rec["fitness_initial"]
    assert rec["hallway"] == "(7, 9)"


def test_high_level_learns_to_reach_the_goal_with_shipped_options():
    skills, _ = load_hallway_skills("dmp")
    config = ContinuousConfig(episodes=40, eval_episodes=10)
    for name in ("smdp_q", "linear_q", "pg"):
        res = learn_and_evaluate(name, config, make_options(skills), seed=0)
        assert res["eval_success"] >= 0.9, name


def test_one_dmp_parameterised_by_each_option_reaches_each_target():
    """WithSettings: a single DMP, its goal set by the option that runs it, serves both options of room 0."""
    from options.option import Option
    from skills.dmp import DMP
    from skills.velocity import VelocityCommand, WithSettings

    dmp = DMP(2, n_basis=8, duration=3.0, dt=0.1, kp=3.0, kd=1.0, feedforward=0.0)
    env = FourRoomsEnv()
    for _, target, init, term in hallway_regions(L)[:2]:
        skill = WithSettings(dmp, goal=cell_center(L, target))
        option = Option.from_skill(VelocityCommand(skill, feedback=1.0), init, term, 60)
        obs, _ = env.reset(seed=0, options={"start": (3, 3)})
        res = run_option(env, obs, option, 0.99, np.random.default_rng(0))
        assert env.cell_of(res.next_obs[:2]) == target
        assert np.allclose(dmp.goal, cell_center(L, target))
    with pytest.raises(AttributeError, match="no setting 'gaol'"):
        WithSettings(dmp, gaol=(0, 0))


def test_a_mid_room_goal_gets_its_own_option_and_is_reached():
    """G2 lies inside a room: the hallway options cannot end there, the added goal option can."""
    from worlds.layouts import G2
    skills, _ = load_hallway_skills("dmp")
    options = make_options(skills, goal=G2)
    assert len(options) == 9 and options[-1].name == f"room 3 -> goal {G2}"
    config = ContinuousConfig(goal="G2", episodes=40, eval_episodes=10)
    res = learn_and_evaluate("smdp_q", config, options, seed=0)
    assert res["eval_success"] >= 0.9
