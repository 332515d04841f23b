"""The README's "your own skill" walkthrough, run as a test so it never rots.

``WALKTHROUGH`` is the exact code block of the README (a custom skill class and a
custom layout, wrapped as options and learned over, in under 40 lines).  If the
README must carry the block, equal to this text.
"""

from __future__ import annotations

import re
from pathlib import Path

WALKTHROUGH = '''\
import numpy as np
from options.abstraction import RoomAbstraction
from options.env import OptionsEnv
from options.learners import QLearning
from options.option import Option
from options.regions import hallway_regions
from options.smdp import evaluate
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Layout
from worlds.physics import cell_center

# Three rooms in a row; the goal G is the east hallway, the agent starts at S.
layout = Layout.from_string("""
#############
#S  #   #   #
#       G   #
#   #   #   #
#############
""")

class GoTo:
    """Your own skill: head for a point (the world takes a velocity command in [-1, 1]^2)."""
    def __init__(self, target):
        self.target = np.asarray(target, dtype=float)
    def act(self, obs):
        d = self.target - obs[:2]
        return d / max(1.0, float(np.linalg.norm(d)))

# One option per (room, hallway of that room): start in the room, stop at the hallway or outside.
options = [Option.from_skill(GoTo(cell_center(layout, hall)), start, stop, time_limit=60,
                             name=f"room {room} -> {hall}")
           for room, hall, start, stop in hallway_regions(layout)]
world = FourRoomsEnv(layout=layout, start="S", max_episode_steps=300)
env = OptionsEnv(world, options, gamma=0.99, observation=RoomAbstraction(layout))
agent = QLearning(env.observation_space.n, env.action_space.n, alpha=0.5, seed=0)
agent.learn(env, total_episodes=20)                                   # learn which option to run
evals = evaluate(agent, env, n_episodes=5)                            # greedy episodes, no learning
print("success:", np.mean([e["success"] for e in evals]), "steps:", evals[0]["steps"])
'''


def test_walkthrough_runs_and_reaches_the_goal():
    scope: dict = {}
    exec(compile(WALKTHROUGH, "README walkthrough", "exec"), scope)
    evals, agent, env = scope["evals"], scope["agent"], scope["env"]
    assert all(e["success"] for e in evals)
    names = [o.name for o in env.options]
    assert names == ["room 0 -> (2, 4)", "room 1 -> (2, 4)", "room 1 -> (2, 8)", "room 2 -> (2, 8)"]
    # decisions happen in the start room (state 0) and at the west hallway (state 3); values discount
    # the goal's +1 by the primitive steps still to go: 0 < Q(0, to the hallway) < Q(3, east) ≤ 1
    assert 0 < agent.q[0, 0] < agent.q[3, 2] <= 1
    assert evals[0]["steps"] < 60


def test_walkthrough_is_under_40_lines():
    assert len(WALKTHROUGH.strip().splitlines()) < 40


def test_readme_block_matches_when_present():
    readme = Path(__file__).resolve().parent.parent / "README.md"
    text = readme.read_text(encoding="utf-8") if readme.exists() else ""
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    ours = [b for b in blocks if "class GoTo" in b]
    assert ours, "README.md lost the 'your own skill' walkthrough"
    for block in ours:
        assert block.strip() == WALKTHROUGH.strip()
