"""The README's "your own skill" walkthrough, run as a test so it never rots.

The walkthrough is the README's ```python block that defines ``class GoTo`` (a custom
skill class and a custom layout, wrapped as options and learned over, in under 40 lines).
Sybil (``conftest.py``) runs every README block as pasted; this file checks what this one
must *do*: the options it builds, the goal reached by the greedy policy, and values that
discount the goal's reward by the steps still to go.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from options.smdp import evaluate

README = Path(__file__).resolve().parent.parent / "README.md"


def walkthrough() -> str:
    """The README's walkthrough block (the one ```python block defining ``class GoTo``)."""
    text = README.read_text(encoding="utf-8") if README.exists() else ""
    ours = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "class GoTo" in b]
    assert len(ours) == 1, f"README.md should carry the 'your own skill' walkthrough once, found {len(ours)}"
    return ours[0]


@pytest.fixture(scope="module")
def scope() -> dict:
    namespace: dict = {}
    exec(compile(walkthrough(), "README walkthrough", "exec"), namespace)
    return namespace


def test_walkthrough_builds_one_option_per_room_and_hallway(scope):
    names = [o.name for o in scope["env"].options]
    assert names == ["room 0 -> (2, 4)", "room 1 -> (2, 4)", "room 1 -> (2, 8)", "room 2 -> (2, 8)"]


def test_walkthrough_agent_reaches_the_goal(scope):
    evals = evaluate(scope["agent"], scope["env"], n_episodes=5)     # greedy episodes, no learning
    assert all(e["success"] for e in evals)
    # two options (room 0 to the west hallway, then room 1 to the goal): fewer steps than one option's limit
    assert all(e["steps"] < 60 for e in evals)


def test_walkthrough_values_discount_the_goal_by_the_steps_to_go(scope):
    # decisions happen in the start room (state 0) and at the west hallway (state 3); values discount
    # the goal's +1 by the primitive steps still to go: 0 < Q(0, to the hallway) < Q(3, east) ≤ 1
    q = scope["agent"].q
    assert 0 < q[0, 0] < q[3, 2] <= 1


def test_walkthrough_is_under_40_lines():
    assert len(walkthrough().strip().splitlines()) < 40
