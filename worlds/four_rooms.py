"""Continuous four rooms: a disk agent among pymunk walls built from a :class:`~worlds.layout.Layout`.

Description
-----------
The Sutton–Precup–Singh four-room map (or any layout) as static walls; a disk
of radius 0.25 (a quarter cell) moves on the floor and must reach the goal
cell.  One layout cell is 1.0 world unit; the physics frame is y-up, cell
``(row, col)`` covers ``x ∈ [col, col+1]``, ``y ∈ [H−1−row, H−row]`` (row 0 on
top, as printed).  ``cell_of``, ``room_of``, ``hallway_of`` and ``cell_center``
map between positions and layout cells.

Action space
------------
``Box(-1, 1, (2,), float32)``, ``a = (ax, ay)``:

==========  =====================================================================
action_type meaning
==========  =====================================================================
velocity    commanded velocity ``max_speed · a`` (default; the control body moves at it)
force       applied force ``max_force · a``
==========  =====================================================================

A command with ``‖a‖ > 1`` (a corner of the box) is scaled onto the unit disk —
the one documented clip.  An action of the wrong shape, with NaN/inf, outside
``[-1, 1]``, or not of real numbers (strings, complex, bools) raises
:class:`ValueError` naming the problem.

Observation space
-----------------
``Box(float32)`` of shape (6,) (or (4,) with ``observe_goal=False``):

===  ==========================  ===============================
idx  observation                 bounds
===  ==========================  ===============================
0-1  agent position x, y         [0, W] × [0, H]
2-3  agent velocity vx, vy       ±2·max_speed
4-5  goal cell centre gx, gy     [0, W] × [0, H]
===  ==========================  ===============================

The speed cap acts before pymunk's contact impulses, so a velocity read after a
step can exceed ``max_speed`` by a few percent; the bounds leave room for it.
``info`` holds ``"cell"`` (the agent's layout cell) and ``"is_success"``.

Dynamics
--------
Each step sets the control once and runs ``substeps`` pure ``space.step(dt/substeps)``
calls (``dt = 0.1`` s).  Velocity drive: the disk is tied to a kinematic control
body moving at the commanded velocity by a ``PivotJoint`` with ``max_bias = 0``
and ``max_force = accel·mass`` (``accel = 20`` units/s²).  Force drive: the
control body rests, so the joint is Coulomb friction ``friction·mass``
(``friction = 2``), and the force ``max_force·a`` (``max_force = 10``) acts every
substep.  The disk's ``velocity_func`` caps its speed at ``max_speed`` (2 units/s);
with ``h = dt/substeps`` the containment rules ``max_speed·h ≤ 0.5·(radius + 1/2)``
(no tunnelling), ``max_speed·h + 2·slop ≤ radius/2`` (the penetration bound
:func:`~worlds.physics.penetration_tolerance` is at most half the radius, so the
centre never enters a wall cell) and ``accel·h ≤ 4·max_speed`` (``friction·h`` in the
force drive) are checked at construction; a :class:`~worlds.physics.PhysicsError`
(a ``ValueError``) names the rule, the value and the allowed range.  Within them the
disk sinks at most ``max_speed·h + 2·slop`` (``slop = 0.002``) into a wall.
Contacts are inelastic and frictionless against walls.  See :mod:`worlds.physics`.

Rewards
-------
``reward="sparse"`` (default): 1 on reaching the goal, 0 otherwise.
``reward="dense"``: the sparse reward plus the potential difference
``shaping · (d(c_t) − d(c_{t+1}))`` where ``d`` is the shortest-path length in
cells (breadth-first on the layout graph) from the agent's cell to the goal cell.

Starting state
--------------
``start=None``: a uniformly drawn free cell, other than the goal, from which the
goal can be reached; the disk placed uniformly within ``±(0.49 − radius)`` of its
centre (inside the cell), at rest.  A cell (tuple,
letter or index) starts at its centre.  ``reset(options={"start": ..., "goal": ...})``
overrides both for one episode; ``options={"position": (x, y), "velocity": (vx, vy)}``
starts the disk at any on-map point of a free cell clear of the walls (a ``ValueError``
naming the value otherwise), moving at a speed ≤ ``max_speed``.  Reset rebuilds the space, so a seed gives
identical trajectories.

Episode end
-----------
terminated: the agent's centre lies in the goal cell.  truncated: after
``max_episode_steps`` steps (default 500).

Arguments
---------
``layout`` (default ``FOUR_ROOMS``), ``goal`` (default the layout's ``G`` cell,
or G1 = (7, 9) for the four rooms), ``start``, ``action_type``, ``reward``,
``shaping`` (0.1), ``max_episode_steps``, ``substeps`` (10), ``dt`` (0.1),
``max_speed`` (2.0), ``radius`` (0.25), ``max_force`` (10, force drive), ``accel``
(20, velocity drive), ``friction`` (2, force drive), ``observe_goal`` (True),
``render_mode`` (``"rgb_array"`` or ``"human"``), ``render_size`` (256).  Invalid
values (including non-real types such as ``"2.0"``) raise a ``ValueError`` naming the
parameter (a ``LayoutError`` for cells, a ``PhysicsError`` for the containment rules);
``radius`` must lie in (0.008, 0.5) and ``render_size`` be an integer ≥ 16.

Rendering
---------
``render_mode="rgb_array"`` returns ``(render_size, render_size, 3)`` uint8 frames
(static layer drawn once, see :mod:`worlds.render`); ``"human"`` shows them in a
pygame window.  ``set_overlay(path=..., text=...)`` draws a planned path (world
points) and a label (e.g. the active option's name) on later frames.

Version history
---------------
* v0: initial version.
* v0 (hardened): the containment rules ``max_speed·h + 2·slop ≤ radius/2`` and
  ``accel·h ≤ 4·max_speed`` (``friction·h`` in the force drive) are checked besides the
  tunnelling rule; actions of strings/complex/bools, non-real parameters and reset
  positions off the map or in a wall cell raise ``ValueError``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from . import physics
from .validation import check_options, declare, flag
from .layout import Cell, Layout
from .layouts import FOUR_ROOMS, G1


def _bfs_distance(layout: Layout, goal: Cell) -> np.ndarray:
    """Shortest-path length in cells from every cell to ``goal`` (``inf`` for walls / unreachable)."""
    dist = np.full((layout.height, layout.width), np.inf)
    dist[goal] = 0.0
    queue = deque([goal])
    while queue:
        cell = queue.popleft()
        for n in layout.neighbours(cell):
            if dist[n] == np.inf:
                dist[n] = dist[cell] + 1.0
                queue.append(n)
    return dist


class FourRoomsEnv(physics.DiskWorld):
    """Continuous four rooms (see the module docstring for the full reference)."""

    window_title = "Skillworks four rooms"

    @declare(**physics.disk_parameters(), observe_goal=flag())
    def __init__(
        self,
        layout: Layout = FOUR_ROOMS,
        goal: Cell | str | int | None = None,
        start: Cell | str | int | None = None,
        action_type: str = "velocity",
        reward: str = "sparse",
        shaping: float = 0.1,
        max_episode_steps: int = 500,
        substeps: int = 10,
        dt: float = 0.1,
        max_speed: float = 2.0,
        radius: float = 0.25,
        max_force: float = 10.0,
        accel: float = 20.0,
        friction: float = 2.0,
        observe_goal: bool = True,
        render_mode: str | None = None,
        render_size: int = 256,
    ):
        self._init_disk(
            layout, action_type, reward, shaping, max_episode_steps, substeps, dt, max_speed, radius,
            max_force, accel, friction, render_mode, render_size,
        )
        self.observe_goal = bool(observe_goal)
        self._default_goal = self._resolve_goal(goal)
        self._default_start = None if start is None else self._layout_cell("start", start)
        self._free = physics.free_mask(layout)
        self._top = layout.height - 1
        self._dense = self.reward_type == "dense"

        W, H, v = float(layout.width), float(layout.height), 2.0 * self.max_speed
        low = [0.0, 0.0, -v, -v] + ([0.0, 0.0] if self.observe_goal else [])
        high = [W, H, v, v] + ([W, H] if self.observe_goal else [])
        self.observation_space = spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._set_goal(self._default_goal)
        self._build(physics.cell_center(layout, layout.cells[0]))

    @property
    def goal(self) -> Cell:
        return self._goal

    # ------------------------------------------------------------ setup
    def _resolve_goal(self, goal) -> Cell:
        if goal is None:
            if "G" in self.layout.named:
                return self.layout.named_cell("G")
            if self.layout is FOUR_ROOMS:
                return G1
            raise ValueError("goal is required: the layout names no 'G' cell")
        return self._layout_cell("goal", goal)

    def _set_goal(self, goal: Cell) -> None:
        self._goal = goal
        self._goal_xy = self.cell_center(goal)
        self._dist = _bfs_distance(self.layout, goal)
        self._start_cells = [c for c in self.layout.cells if c != goal and self._dist[c] < np.inf]

    def _build(self, position: Sequence[float]) -> None:
        self._add_agent(self._new_space(), position)

    @staticmethod
    def _pair(name: str, value: Any) -> tuple[float, float]:
        """``value`` as two finite reals (a ``ValueError`` naming ``name`` otherwise)."""
        try:
            a, b = value
        except (TypeError, ValueError):
            raise ValueError(f"reset {name} must be a pair (x, y) of real numbers, got {value!r}") from None
        return (physics.check_real(f"reset {name}[0]", a), physics.check_real(f"reset {name}[1]", b))

    def _check_position(self, position: Sequence[float]) -> tuple[float, float]:
        """A free, on-map position whose disk touches no wall (else ``ValueError`` naming the value and the range)."""
        x, y = self._pair("position", position)
        W, H = self.layout.width, self.layout.height
        if not (0.0 <= x <= W and 0.0 <= y <= H):
            raise ValueError(f"reset position {(x, y)} is off the map: x must lie in [0, {W}] and y in [0, {H}]")
        r, c = self.cell_of((x, y))
        if not (0 <= r < H and 0 <= c < W and self._free[r, c]):
            raise ValueError(f"reset position {(x, y)} lies in the wall cell {(r, c)}")
        depth = physics.disk_rect_penetration(np.array([[x, y]]), self.radius, self.wall_rects)[0]
        if depth > 0:
            raise ValueError(f"reset position {(x, y)} puts the disk {depth:.3g} units into a wall")
        return (x, y)

    def _check_velocity(self, velocity: Sequence[float] | None) -> tuple[float, float] | None:
        if velocity is None:
            return None
        vx, vy = self._pair("velocity", velocity)
        if math.hypot(vx, vy) > self.max_speed:
            raise ValueError(f"reset velocity must be finite with speed ≤ max_speed = {self.max_speed}, got {(vx, vy)}")
        return (vx, vy)

    def _obs(self, x: float, y: float, vx: float, vy: float) -> np.ndarray:
        if self.observe_goal:
            return np.array((x, y, vx, vy, self._goal_xy[0], self._goal_xy[1]), dtype=np.float32)
        return np.array((x, y, vx, vy), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = check_options(options, ("start", "goal", "position", "velocity"), "FourRoomsEnv.reset")
        goal = self._layout_cell("goal", options["goal"]) if options.get("goal") is not None else self._default_goal
        if goal != self._goal:
            self._set_goal(goal)
        start = options.get("start", self._default_start)
        if options.get("position") is not None:
            position = self._check_position(options["position"])
        elif start is not None:
            start = self._layout_cell("start", start)
            position = self.cell_center(start)
        else:
            cells = self._start_cells
            if not cells:
                raise ValueError(f"no free cell other than the goal {goal} to start from")
            cell = cells[int(self.np_random.integers(len(cells)))]
            jitter = self.np_random.uniform(-1.0, 1.0, size=2) * max(0.0, 0.5 - self.radius - 0.01)
            cx, cy = self.cell_center(cell)
            position = (cx + float(jitter[0]), cy + float(jitter[1]))
        velocity = self._check_velocity(options.get("velocity"))
        self._build(position)
        if velocity is not None:
            self.agent.body.velocity = velocity  # the initial state, set once before any step
        self._steps = 0
        self._d = self._dist[self.cell_of(position)]
        if self.render_mode == "human":
            self.render()
        return self._obs(*self.agent.state()), {"cell": self.cell_of(position)}

    # ------------------------------------------------------------ step
    def step(self, action):
        ax, ay = physics.check_action(action, 2)
        self._command_and_simulate(ax, ay)
        x, y, vx, vy = self._state()
        cell = (self._top - math.floor(y), math.floor(x))
        terminated = cell == self._goal
        reward = 1.0 if terminated else 0.0
        if self._dense:
            d = self._dist[cell] if self._free[cell] else self._d
            reward += self.shaping * float(self._d - d)
            self._d = d
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps and not terminated
        if self.render_mode == "human":
            self.render()
        return self._obs(x, y, vx, vy), reward, terminated, truncated, {"cell": cell, "is_success": terminated}

    # ------------------------------------------------------------ rendering
    def _frame(self) -> np.ndarray:
        from .render import AGENT, GOAL, Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.layout, self.render_size)
        x, y = self.agent.body.position
        gx, gy = self._goal_xy
        goal_box = (gx, gy, 0.0, 0.5, 0.5, GOAL)
        return self._renderer.frame(
            disks=[(x, y, self.radius, AGENT)],
            boxes=[goal_box],
            path=self._overlay.get("path"),
            text=self._overlay.get("text"),
        )
