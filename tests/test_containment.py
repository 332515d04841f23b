"""Containment and input-validation properties of the worlds (hypothesis, the "ci" profile of conftest.py).

* Over the whole *accepted* parameter space of FourRoomsEnv and KitchenEnv (drawn as fractions of each
  documented bound, the bound itself included) and adversarial held commands, the agent and the blocks never
  sink into a wall deeper than the documented penetration bound and their centres never leave the free cells.
* Every parameter set is accepted or rejected exactly as an independent statement of the rules says, and a
  rejection is the library's ValueError naming the parameter.
* ``step``/``reset`` of every world with junk inputs either work or raise the library's ValueError.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.kitchen import MASS_RANGE, KitchenEnv
from worlds.layout import Layout
from worlds.particle import ParticleEnv
from worlds.pendulum import PendulumEnv

SLOP = physics.COLLISION_SLOP
EPS = 1e-9

# ---------------------------------------------------------------- the rules, stated independently of the library


def speed_limit(radius: float, h: float) -> float:
    """The largest max_speed the rules allow: tunnelling and penetration ≤ radius/2."""
    return min(0.5 * (radius + 0.5) / h, (0.5 * radius - 2 * SLOP) / h)


def violated(radius, max_speed, h, accel) -> str | None:
    """The name of the parameter whose rule fails first, or None."""
    if not 4 * SLOP < radius < 0.5:
        return "radius"
    if max_speed * h > 0.5 * (radius + 0.5) or max_speed * h + 2 * SLOP > 0.5 * radius:
        return "max_speed"
    if accel * h > 4 * max_speed:
        return "accel"
    return None


COMMANDS = [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]

fraction = st.one_of(st.just(1.0), st.floats(0.05, 1.0))
held_commands = st.lists(st.tuples(st.sampled_from(COMMANDS), st.integers(10, 60)), min_size=3, max_size=8)

NARROW = Layout.from_string(
    """
    #########
    #...#...#
    #.......#
    #...#...#
    ##.###.##
    #...#...#
    #.......#
    #########
    """
)


def disk_params(draw, action_type):
    radius = draw(st.one_of(st.sampled_from([0.0081, 0.05, 0.25, 0.4999]), st.floats(0.009, 0.499)))
    substeps = draw(st.integers(1, 30))
    dt = draw(st.sampled_from([0.02, 0.05, 0.1, 0.2]))
    h = dt / substeps
    top = speed_limit(radius, h)
    if top <= 0:
        return None
    max_speed = top * draw(fraction)
    joint = 4 * max_speed / h * draw(fraction)
    kw = dict(radius=radius, substeps=substeps, dt=dt, max_speed=max_speed, action_type=action_type,
              max_force=draw(st.sampled_from([0.1, 10.0, 1e4])))
    kw["accel" if action_type == "velocity" else "friction"] = joint
    return kw


def check_agent(env, tol):
    x, y = env.agent_position
    depth = physics.disk_rect_penetration(np.array([[x, y]]), env.radius, env.wall_rects)[0]
    assert depth <= tol + EPS, f"agent {depth:.4g} deep into a wall, bound {tol:.4g}"
    r, c = env.cell_of((x, y))
    assert 0 <= r < env.layout.height and 0 <= c < env.layout.width and (r, c) in env.layout.index, (x, y)


def run_commands(env, commands, check):
    for (ax, ay), k in commands:
        for _ in range(k):
            action = np.array([ax, ay] + [1.0] * (env.action_space.shape[0] - 2), dtype=np.float32)
            env.step(action)
            check()


# ---------------------------------------------------------------- four rooms


@given(data=st.data(), action_type=st.sampled_from(["velocity", "force"]), narrow=st.booleans(),
       commands=held_commands, seed=st.integers(0, 2**16))
def test_fourrooms_contains_agent_over_accepted_parameters(data, action_type, narrow, commands, seed):
    kw = data.draw(st.composite(lambda d: disk_params(d, action_type))())
    if kw is None:
        return
    env = FourRoomsEnv(layout=NARROW, goal=(1, 1), **kw) if narrow else FourRoomsEnv(**kw)
    env.reset(seed=seed)
    tol = physics.penetration_tolerance(env.max_speed, env.dt / env.substeps)
    assert tol <= 0.5 * env.radius + EPS
    run_commands(env, commands, lambda: check_agent(env, tol))


@given(radius=st.floats(1e-4, 0.7), max_speed=st.floats(0.01, 200.0), substeps=st.integers(1, 20),
       accel=st.floats(0.1, 1e5))
def test_fourrooms_accepts_exactly_the_rules(radius, max_speed, substeps, accel):
    h = 0.1 / substeps
    bad = violated(radius, max_speed, h, accel)
    if bad is None:
        FourRoomsEnv(radius=radius, max_speed=max_speed, substeps=substeps, accel=accel)
    else:
        with pytest.raises(ValueError, match=bad):
            FourRoomsEnv(radius=radius, max_speed=max_speed, substeps=substeps, accel=accel)


def test_reported_escape_is_refused_and_names_the_bound():
    with pytest.raises(physics.PhysicsError, match=r"max_speed = 25.0 .* radius/2 = 0.005 \(allowed max_speed ≤ 0.1"):
        FourRoomsEnv(start=(1, 1), radius=0.01, max_speed=25.0)
    with pytest.raises(physics.PhysicsError, match=r"accel = 5000.0 .* \(allowed accel ≤ 800\)"):
        FourRoomsEnv(accel=5000.0)
    with pytest.raises(physics.PhysicsError, match=r"friction = 1000.0 .* \(allowed friction ≤ 800\)"):
        FourRoomsEnv(action_type="force", friction=1000.0)


def test_fastest_accepted_small_disk_stays_out_of_the_walls():
    """The reported case (start (1, 1), constant diagonal) at the fastest speed the rules allow for radius 0.01."""
    h = 0.01
    env = FourRoomsEnv(start=(1, 1), radius=0.01, max_speed=speed_limit(0.01, h))
    env.reset(seed=0)
    tol = physics.penetration_tolerance(env.max_speed, h)
    run_commands(env, [((1.0, 1.0), 300), ((-1.0, 1.0), 300)], lambda: check_agent(env, tol))


@pytest.mark.parametrize("value", [1 + 2j, "0.5", True, None, {"a": 1}])
@pytest.mark.parametrize("name", ["max_speed", "radius", "accel", "dt", "shaping", "substeps"])
def test_non_real_parameters_are_refused(name, value):
    with pytest.raises(ValueError, match=name):
        FourRoomsEnv(**{name: value})


@pytest.mark.parametrize("action", [[0.5 + 0j, 0.0], ["0.5", "0.5"], "0.5", [True, False], [None, 0.0]])
@pytest.mark.parametrize("make", [FourRoomsEnv, lambda: KitchenEnv(n_blocks=1)])
def test_non_real_actions_are_refused(make, action):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize("position", [(-3.0, 5.5), (5.5, 14.0), (0.5, 0.5), (6.5, 6.5), (1.1, 1.5), "xy", (1.5,)])
def test_reset_position_must_be_free_and_on_the_map(position):
    env = FourRoomsEnv()
    with pytest.raises(ValueError, match="reset position"):
        env.reset(options={"position": position})
    obs, info = env.reset(options={"position": (1.5, 1.5)})
    assert info["cell"] == (11, 1)


# ---------------------------------------------------------------- kitchen


def check_blocks(env, tol):
    p = env.block_poses()
    corners = physics.box_corners(p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2]), env._half, env._half)
    depth = physics.polygon_rect_penetration(corners, env.wall_rects)
    assert depth.max() <= tol + EPS, f"block {depth.max():.4g} deep into a wall, bound {tol:.4g}"
    for x, y in p[:, :2]:
        r, c = env.cell_of((x, y))
        assert (r, c) in env.layout.index, (x, y)


@settings(max_examples=25)
@given(data=st.data(), action_type=st.sampled_from(["velocity", "force"]), gripper=st.booleans(),
       n_blocks=st.integers(1, 4), commands=held_commands, seed=st.integers(0, 2**16))
def test_kitchen_contains_agent_and_blocks_over_accepted_parameters(data, action_type, gripper, n_blocks,
                                                                    commands, seed):
    kw = data.draw(st.composite(lambda d: disk_params(d, action_type))())
    if kw is None:
        return
    h = kw["dt"] / kw["substeps"]
    min_size = 4 * physics.block_penetration_tolerance(kw["max_speed"], h)
    if min_size > 0.7:
        return
    sizes = data.draw(st.lists(st.one_of(st.just(min_size), st.just(0.7), st.floats(min_size, 0.7)),
                               min_size=n_blocks, max_size=n_blocks))
    lo, hi = MASS_RANGE
    masses = data.draw(st.lists(st.one_of(st.sampled_from([lo, 1.0, hi]), st.floats(lo, hi)),
                                min_size=n_blocks, max_size=n_blocks))
    floor = 8 * kw["max_speed"] / h * data.draw(fraction)
    env = KitchenEnv(n_blocks=n_blocks, block_size=sizes, block_mass=masses, gripper=gripper,
                     floor_friction=floor, **kw)
    env.reset(seed=seed)
    tol = physics.penetration_tolerance(env.max_speed, h)
    btol = physics.block_penetration_tolerance(env.max_speed, h)
    check_blocks(env, btol)

    def check():
        check_agent(env, tol)
        check_blocks(env, btol)

    run_commands(env, commands, check)


@given(block_size=st.floats(0.01, 1.0), block_mass=st.floats(1e-4, 1e4), max_speed=st.floats(0.5, 10.0),
       substeps=st.integers(1, 12))
def test_kitchen_accepts_exactly_the_rules(block_size, block_mass, max_speed, substeps):
    h = 0.1 / substeps
    kw = dict(n_blocks=1, block_size=block_size, block_mass=block_mass, max_speed=max_speed, substeps=substeps)
    bad = violated(0.25, max_speed, h, 20.0) or ("floor_friction" if 2.0 * h > 8 * max_speed else None)
    if bad is None and not 4 * (2 * max_speed * h + 2 * SLOP) <= block_size <= 0.7:
        bad = "block_size"
    if bad is None and not MASS_RANGE[0] <= block_mass <= MASS_RANGE[1]:
        bad = "block_mass"
    if bad is None:
        KitchenEnv(**kw)
    else:
        with pytest.raises(ValueError, match=bad):
            KitchenEnv(**kw)


@given(seed=st.integers(0, 2**16), start=st.sampled_from([None, (6, 6), (3, 1), (1, 1)]),
       size=st.sampled_from([0.3, 0.6, 0.7]), n_blocks=st.integers(1, 6))
def test_kitchen_reset_never_overlaps_agent_blocks_or_walls(seed, start, size, n_blocks):
    env = KitchenEnv(n_blocks=n_blocks, block_size=size, start=start)
    env.reset(seed=seed)
    p = env.block_poses()
    corners = physics.box_corners(p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2]), env._half, env._half)
    assert physics.polygon_rect_penetration(corners, env.wall_rects).max() < 0
    agent = np.asarray(env.agent_position)
    for b in env.blocks:
        assert b.shape.point_query(tuple(agent)).distance > env.radius
    for i in range(n_blocks):  # blocks apart: each lies inside its own cell
        for j in range(i + 1, n_blocks):
            assert env.cell_of(p[i, :2]) != env.cell_of(p[j, :2])


def test_kitchen_reset_start_on_a_default_block_cell_is_refused():
    env = KitchenEnv(n_blocks=1, block_cells=[(3, 3)])
    with pytest.raises(ValueError, match=r"start \(3, 3\) is one of the block cells"):
        env.reset(options={"start": (3, 3)})


def test_light_block_in_the_gripper_stays_out_of_walls():
    """Regression: a light held block used to be dragged through walls (and then off the map)."""
    env = KitchenEnv(n_blocks=1, block_mass=MASS_RANGE[0], gripper=True, block_cells=[(6, 5)], start=(6, 6))
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([-1.0, 0.0, 1.0]))
    assert env.held == 0
    btol = physics.block_penetration_tolerance(env.max_speed, env.dt / env.substeps)
    run_commands(env, [((-1.0, 0.3), 60), ((0.0, -1.0), 60), ((1.0, 1.0), 80)], lambda: check_blocks(env, btol))


# ---------------------------------------------------------------- junk inputs to every world

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=2), st.text(max_size=4),
    st.lists(st.one_of(st.floats(-2, 2), st.integers(-2, 2), st.text(max_size=2), st.complex_numbers(max_magnitude=2)),
             max_size=4),
    st.tuples(st.floats(-20, 20), st.floats(-20, 20)), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
option_keys = {
    "fourrooms": ["start", "goal", "position", "velocity", "bogus"],
    "kitchen": ["start", "blocks", "bogus"],
    "particle": ["bogus"],
    "pendulum": ["bogus"],
}
MAKERS = {"fourrooms": FourRoomsEnv, "kitchen": lambda: KitchenEnv(n_blocks=2, gripper=True),
          "particle": ParticleEnv, "pendulum": PendulumEnv}


@settings(max_examples=30)
@given(world=st.sampled_from(sorted(MAKERS)), data=st.data())
def test_step_and_reset_with_junk_work_or_raise_value_error(world, data):
    env = MAKERS[world]()
    options = data.draw(st.one_of(st.none(), junk, st.dictionaries(st.sampled_from(option_keys[world]), junk,
                                                                   max_size=2)))
    try:
        env.reset(seed=0, options=options)
    except ValueError:
        env.reset(seed=0)
    for action in data.draw(st.lists(st.one_of(junk, st.just(env.action_space.sample())), min_size=1, max_size=5)):
        try:
            obs, reward, *_ = env.step(action)
        except ValueError:
            continue
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)


# ---------------------------------------------------------------- particle and pendulum constructors


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"target": (np.nan, 0.0)}, "target"), ({"target": (0.0, np.inf)}, "target"), ({"target": "ab"}, "target"),
    ({"target": (1.0, 2.0, 3.0)}, "target"), ({"target": (1j, 0)}, "target"),
    ({"max_steps": 0}, "max_steps"), ({"max_steps": 2.5}, "max_steps"), ({"max_steps": "10"}, "max_steps"),
    ({"max_steps": True}, "max_steps"), ({"reset_mode": "random"}, "reset_mode"), ({"render_mode": "x"}, "render_mode"),
])
def test_particle_refuses_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ParticleEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"damping": np.nan}, "damping"), ({"damping": -0.1}, "damping"), ({"damping": "0.1"}, "damping"),
    ({"damping": 1j}, "damping"), ({"damping": np.inf}, "damping"), ({"max_steps": 0}, "max_steps"),
    ({"max_steps": 1.5}, "max_steps"), ({"max_steps": "5"}, "max_steps"), ({"reset_mode": "x"}, "reset_mode"),
    ({"render_mode": "x"}, "render_mode"),
])
def test_pendulum_refuses_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PendulumEnv(**kwargs)


@pytest.mark.parametrize("action", [[0.5 + 1j, 0.0], ["0.5", "0.5"], [True, False]])
def test_particle_refuses_non_real_actions(action):
    env = ParticleEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
