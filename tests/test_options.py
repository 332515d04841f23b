"""Options, hallway options and call-and-return execution (SMDP semantics of the one transition type)."""

import numpy as np
import pytest

from options.execution import RunawayOptionError, run_option
from options.room_options import hallway_options
from options.option import InitiationError, Option, TabularOption, initiation_mask
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS, START

GAMMA = 0.9
CORRIDOR = Layout.from_string("""
#######
#S...G#
#######
""")


def right_option(**kw):
    return Option("right", policy=lambda s: 3, **kw)


def test_smdp_transition_discount_is_gamma_to_k_with_discounted_rewards(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    env.arrival[:] = 0.5  # a reward on every arrival: the sum must be discounted step by step
    env.terminal[:] = False
    obs, _ = env.reset(seed=0)
    res = run_option(env, obs, right_option(time_limit=3), GAMMA, np.random.default_rng(0))
    t = res.transition
    assert t.k == 3 and len(res.trace) == 3
    assert t.discount == pytest.approx(GAMMA ** 3)
    assert t.reward == pytest.approx(0.5 * (1 + GAMMA + GAMMA ** 2))
    assert t.next_obs == CORRIDOR.index[(1, 4)] and not t.terminated
    assert [s.discount for s in res.trace] == [GAMMA] * 3


def test_a_step_budget_truncates_but_a_time_limit_terminates_the_option(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    obs, _ = env.reset(seed=0)
    cut = run_option(env, obs, right_option(time_limit=3), GAMMA, np.random.default_rng(0), max_steps=2).transition
    assert cut.k == 2 and cut.truncated and not cut.terminated and cut.discount == pytest.approx(GAMMA ** 2)
    obs, _ = env.reset(seed=0)
    own = run_option(env, obs, right_option(time_limit=2), GAMMA, np.random.default_rng(0)).transition
    assert own.k == 2 and not own.truncated and not own.terminated


def test_the_safety_cap_names_the_option_also_when_it_is_called_by_another(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    env.terminal[:] = False
    wall = Option("into the wall", policy=lambda s: 2)                      # left at the west wall: stays put
    outer = Option("caller", policy=lambda s: wall)
    obs, _ = env.reset(seed=0)
    with pytest.raises(RunawayOptionError, match="option 'into the wall' ran 50 primitive steps"):
        run_option(env, obs, outer, GAMMA, np.random.default_rng(0), max_option_steps=50)
    obs, _ = env.reset(seed=0)
    res = run_option(env, obs, wall, GAMMA, np.random.default_rng(0), max_steps=20_000, max_option_steps=None)
    assert res.transition.k == 20_000 and res.transition.truncated          # None: the caller meant it
    with pytest.raises(ValueError, match="max_option_steps"):
        run_option(env, obs, wall, GAMMA, np.random.default_rng(0), max_option_steps=0)


def test_option_ending_the_episode_delivers_goal_reward_with_discount_zero(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    obs, _ = env.reset(seed=0)
    res = run_option(env, obs, right_option(), GAMMA, np.random.default_rng(0))
    t = res.transition
    assert t.terminated and t.discount == 0.0 and t.k == 4
    assert t.reward == pytest.approx(GAMMA ** 3)  # the +1 arrives on the 4th step
    assert res.trace[-1].terminated and res.trace[-1].discount == 0.0


def test_running_outside_initiation_names_the_option(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    obs, _ = env.reset(seed=0)
    opt = right_option(initiation=lambda s: s != obs)
    with pytest.raises(InitiationError, match="'right'.*initiation set"):
        run_option(env, obs, opt, GAMMA, np.random.default_rng(0))


def test_options_call_options(make_grid_env):
    env = make_grid_env(CORRIDOR, CORRIDOR.named_cell("G"), (1, 1))
    obs, _ = env.reset(seed=0)
    two_right = right_option(time_limit=2)
    outer = Option("twice", policy=lambda s: two_right, time_limit=3)
    res = run_option(env, obs, outer, GAMMA, np.random.default_rng(0))
    # the time limit counts primitive steps: two calls of a 2-step option → 4 steps > 3, stops after the second
    assert res.transition.k == 4 and res.transition.terminated
    assert [t.action for t in res.trace] == [3, 3, 3, 3]


def test_primitive_option_is_one_step():
    p = Option.primitive(2)
    assert p.is_primitive and p.time_limit == 1 and p.termination(0) == 1.0 and p.policy(5) == 2


def test_bad_time_limit():
    with pytest.raises(ValueError, match="time_limit"):
        Option("x", policy=lambda s: 0, time_limit=0)


def test_from_skill_requires_act():
    class Skill:
        def __init__(self):
            self.resets = 0

        def reset(self, obs):
            self.resets += 1

        def act(self, obs):
            return 1

    skill = Skill()
    opt = Option.from_skill(skill, termination=lambda s: 1.0)
    opt.reset(0)
    assert opt.policy(0) == 1 and skill.resets == 1
    with pytest.raises(TypeError, match="no act"):
        Option.from_skill(object())


def test_hallway_options_structure():
    opts = hallway_options(FOUR_ROOMS)
    assert len(opts) == 8
    for o in opts:
        room_id = int(o.name.split()[1])
        room = FOUR_ROOMS.rooms[room_id]
        target = tuple(int(x) for x in o.name.split("(")[1].rstrip(")").split(","))
        doors = [h for h in FOUR_ROOMS.hallways if room_id in FOUR_ROOMS.hallway_rooms[h]]
        other = [h for h in doors if h != target]
        assert len(other) == 1
        expected_init = {FOUR_ROOMS.index[c] for c in room | set(other)}
        assert set(np.flatnonzero(o.init)) == expected_init
        assert set(np.flatnonzero(o.beta == 0.0)) == {FOUR_ROOMS.index[c] for c in room}


def test_hallway_options_reach_their_hallway_on_shortest_in_room_paths(make_grid_env):
    import networkx as nx
    for o in hallway_options(FOUR_ROOMS):
        room_id = int(o.name.split()[1])
        target = tuple(int(x) for x in o.name.split("(")[1].rstrip(")").split(","))
        sub = FOUR_ROOMS.graph.subgraph(FOUR_ROOMS.rooms[room_id] | {target})
        dist = nx.single_source_shortest_path_length(sub, target)
        env = make_grid_env(FOUR_ROOMS, target, START)
        for cell in FOUR_ROOMS.rooms[room_id]:
            env.reset(options={"start": FOUR_ROOMS.index[cell]})
            res = run_option(env, FOUR_ROOMS.index[cell], o, GAMMA, np.random.default_rng(0))
            assert res.transition.next_obs == FOUR_ROOMS.index[target]
            assert res.transition.k == dist[cell]


def test_hallway_options_on_another_layout():
    layout = Layout.from_string("""
    #########
    #...#...#
    #.......#
    #...#...#
    ##.###.##
    #.......#
    #########
    """)
    opts = hallway_options(layout)
    assert len(layout.rooms) == 3
    assert len(opts) == sum(len(layout.hallway_rooms[h]) for h in layout.hallways)


def test_hallway_options_need_hallways():
    with pytest.raises(ValueError, match="no hallways"):
        hallway_options(Layout.from_string("####\n#..#\n####"))


def test_initiation_mask_and_tabular_validation():
    opts = hallway_options(FOUR_ROOMS)
    mask = initiation_mask(opts, FOUR_ROOMS.index[START])
    assert mask.tolist() == [True, True] + [False] * 6
    with pytest.raises(ValueError, match="beta has shape"):
        TabularOption("bad", np.ones(3, bool), np.zeros(3, int), np.ones(2))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        TabularOption("bad", np.ones(3, bool), np.zeros(3, int), np.full(3, 2.0))
    with pytest.raises(ValueError, match="no action in state"):
        TabularOption("bad", np.ones(2, bool), np.array([0, -1]), np.ones(2)).policy(1)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, np.bool_(True), "1", None])
def test_check_positive_refuses_what_is_not_a_finite_positive_real(bad):
    from options.core.checks import check_positive

    with pytest.raises(ValueError, match=r"^lr = .*: must be a finite real number > 0"):
        check_positive(bad, "lr")


def test_check_positive_returns_a_float_and_admits_zero_only_when_asked():
    from options.core.checks import check_positive

    assert check_positive(np.float32(0.5), "lr") == 0.5 and type(check_positive(3, "lr")) is float
    assert check_positive(0, "penalty", allow_zero=True) == 0.0
    with pytest.raises(ValueError, match="penalty = -1: must be a finite real number ≥ 0"):
        check_positive(-1, "penalty", allow_zero=True)


@pytest.mark.parametrize("bad", [-1, 3.0, True, np.bool_(False), "3", float("nan"), None])
def test_check_natural_refuses_what_is_not_a_non_negative_integer(bad):
    from options.core.checks import check_natural

    with pytest.raises(ValueError, match=r"^seed = .*: must be an integer ≥ 0"):
        check_natural(bad, "seed")


def test_check_natural_returns_an_int_and_none_only_when_optional():
    from options.core.checks import check_natural

    assert check_natural(0, "seed") == 0 and type(check_natural(np.int64(7), "seed")) is int
    assert check_natural(None, "seed", optional=True) is None
    with pytest.raises(ValueError, match="seed = -2: must be an integer ≥ 0 or None"):
        check_natural(-2, "seed", optional=True)
