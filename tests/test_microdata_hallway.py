"""The model-based hallway skill: its linear model against the drive's closed form, its MPC, its loop."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from options.regions import hallway_regions
from skills.dynamics import LinearGaussianModel, TransitionBuffer
from benchmarks.experiments.microdata_hallway import (MicrodataHallwayConfig, ModelMPCSkill, explore, fit_model,
                                                      model_based_episodes, peer_episodes)
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layouts import FOUR_ROOMS

ACCEL, DT, MAX_SPEED, RADIUS = 20.0, 0.1, 2.0, 0.25
ROOM, OPTION = 0, 0


def fitted(seed: int = 0, steps: int = 60) -> tuple[FourRoomsEnv, LinearGaussianModel]:
    env = FourRoomsEnv(FOUR_ROOMS)
    env.reset(seed=seed)
    buf = TransitionBuffer(4, 2)
    buf.extend(*explore(env, FOUR_ROOMS, ROOM, steps, np.random.default_rng(seed)))
    return env, fit_model(buf, FOUR_ROOMS)


def open_transitions(env: FourRoomsEnv, n: int, rng: np.random.Generator):
    """Held-out transitions clear of the walls whose velocity change the drive reaches within the step."""
    walls = physics.wall_rects(FOUR_ROOMS)
    cells = np.array([physics.cell_center(FOUR_ROOMS, c) for c in FOUR_ROOMS.rooms[ROOM]])
    lo, hi = cells.min(axis=0), cells.max(axis=0)
    S, A, S2 = [], [], []
    while len(S) < n:
        p = rng.uniform(lo, hi)
        if physics.disk_rect_penetration(p[None], RADIUS + 2 * MAX_SPEED * DT, walls)[0] > 0:
            continue
        v = rng.uniform(-1, 1, 2) * 0.7
        a = rng.uniform(-1, 1, 2) * 0.7
        if np.linalg.norm(MAX_SPEED * a - v) > ACCEL * DT:
            continue
        obs, _ = env.reset(options={"position": tuple(p), "velocity": tuple(v)})
        nxt, *_ = env.step(a.astype(np.float32))
        S.append(obs[:4])
        A.append(a)
        S2.append(nxt[:4])
    return np.array(S, float), np.array(A), np.array(S2, float)


def test_one_episode_model_predicts_open_area_transitions():
    # While ‖max_speed·a − v‖ ≤ accel·dt the drive reaches v' = max_speed·a exactly (linear), and the
    # position falls short of x + dt·v' by the ramp ‖Δv‖²/(2·accel) ≤ accel·dt²/2 = 0.1: the model,
    # linear in (s, a), can be off by at most that in position; in velocity only the fit's error remains.
    env, model = fitted(seed=0)
    np.testing.assert_allclose(model.B[2:], MAX_SPEED * np.eye(2), atol=0.05)
    S, A, S2 = open_transitions(env, 100, np.random.default_rng(123))
    mean, _ = model.predict(S, A)
    err = np.abs(mean - S2)
    assert err[:, :2].max() <= ACCEL * DT ** 2 / 2
    assert err[:, 2:].max() <= 0.05 * MAX_SPEED


def test_mpc_commands_lie_in_the_box():
    _, model = fitted(seed=1)
    room, target, _, _ = hallway_regions(FOUR_ROOMS)[OPTION]
    skill = ModelMPCSkill(model, FOUR_ROOMS, room, target, MicrodataHallwayConfig(horizon=6, iterations=2))
    rng = np.random.default_rng(0)
    skill.reset(np.array([2.5, 8.5, 0.0, 0.0, 0.0, 0.0]))
    U = np.array([skill.act(np.concatenate([rng.uniform(0, 11, 2), rng.uniform(-4, 4, 2), [0, 0]]))
                  for _ in range(40)])
    assert U.shape == (40, 2) and np.all(np.abs(U) <= 1.0)
    assert np.abs(U).max() == pytest.approx(1.0)            # far-off states saturate the box, not beyond it


def test_reference_walks_the_path_at_its_speed():
    _, model = fitted(seed=0)
    room, target, _, _ = hallway_regions(FOUR_ROOMS)[OPTION]
    config = MicrodataHallwayConfig()
    R = ModelMPCSkill(model, FOUR_ROOMS, room, target, config).reference((1.6, 9.4))
    np.testing.assert_allclose(R[0, :2], (1.6, 9.4))
    np.testing.assert_allclose(R[-1], [*physics.cell_center(FOUR_ROOMS, target), 0.0, 0.0])
    steps = np.linalg.norm(np.diff(R[:, :2], axis=0), axis=1)
    assert np.all(steps <= config.reference_speed * DT + 1e-9)
    np.testing.assert_allclose(R[:-1, 2:] * DT, np.diff(R[:, :2], axis=0))


def test_refit_loop_counts_episodes_until_the_goal():
    config = MicrodataHallwayConfig(explore_steps=8, heldout_starts=6, options=(1,))
    out = model_based_episodes(1, config)
    curve = out["success_curve"]
    assert out["episodes"] == len(curve) and curve[-1] >= config.goal
    assert all(c < config.goal for c in curve[:-1])
    assert (out["transitions"] > config.explore_steps) == (len(curve) > 1)


@pytest.mark.parametrize("kwargs, match", [({"explore_steps": 0}, "explore_steps"), ({"options": (8,)}, "options"),
                                           ({"reference_speed": 0.0}, "reference_speed"), ({"goal": 1.5}, "goal"),
                                           ({"explore_sigma": -1.0}, "explore_sigma")])
def test_bad_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MicrodataHallwayConfig(**kwargs)


def test_bad_skill_input_raises():
    room, target, _, _ = hallway_regions(FOUR_ROOMS)[OPTION]
    with pytest.raises(TypeError, match="fitted LinearGaussianModel"):
        ModelMPCSkill(LinearGaussianModel(), FOUR_ROOMS, room, target)
    _, model = fitted(seed=0)
    with pytest.raises(ValueError, match="room 0 and target"):
        ModelMPCSkill(model, FOUR_ROOMS, room, (10, 6))
    skill = ModelMPCSkill(model, FOUR_ROOMS, room, target)
    with pytest.raises(ValueError, match="needs the observation"):
        skill.reset(None)
    with pytest.raises(ValueError, match="kind"):
        peer_episodes("ppo", 0, MicrodataHallwayConfig())
    with pytest.raises(ValueError, match="index must be a hallway option index in \\[0, 8\\), got -1"):
        model_based_episodes(-1, MicrodataHallwayConfig())


SCRIPT = ("import json, numpy as np; from tests.test_microdata_hallway import fitted; "
          "m = fitted(seed=7)[1]; print(json.dumps(np.concatenate([m.A.ravel(), m.B.ravel(), m.c]).tolist()))")


def test_seed_reproduces_the_model_in_a_new_process():
    _, model = fitted(seed=7)
    here = np.concatenate([model.A.ravel(), model.B.ravel(), model.c]).tolist()
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True,
                         cwd=str(Path(__file__).resolve().parents[1]))
    assert json.loads(out.stdout.strip().splitlines()[-1]) == here
    assert fitted(seed=8)[1].c.tolist() != model.c.tolist()
