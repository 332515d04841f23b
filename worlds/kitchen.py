"""The kitchen: a disk agent pushes (or grasps, carries and places) blocks onto named target regions.

Description
-----------
"Cleaning up a kitchen": a room given as a :class:`~worlds.layout.Layout`
(default :data:`KITCHEN`) holds ``n_blocks`` square blocks (dishes) resting on
the floor with top-down friction, and target regions drawn in the map with
letters — ``s`` sink, ``h`` shelf, ``b`` bin by default.  Block ``i`` belongs to
target ``assignment[i]``.  The agent is the disk of :mod:`worlds.four_rooms`
(same drive, speed cap and units: one cell = 1 world unit, y up).  With
``gripper=True`` a third action component grasps: it pins a touching block to
the agent (a ``PivotJoint`` + ``GearJoint``), lifting it off the floor (its floor
friction is switched off and it no longer collides with the agent, still with
walls and other blocks) until released.

Action space
------------
``Box(-1, 1, (2,), float32)``, or ``(3,)`` with ``gripper=True``:

===  ========================================================================
idx  action
===  ========================================================================
0-1  velocity command ``max_speed·a`` (or force ``max_force·a`` with ``action_type="force"``)
2    grip: ``> 0`` grasp the nearest touching block (within ``grasp_margin``) and hold it;
     ``≤ 0`` release it
===  ========================================================================

``‖a[0:2]‖ > 1`` is scaled onto the unit disk (the one documented clip); wrong
shape, NaN/inf, values outside ``[-1, 1]`` or values that are not real numbers
(strings, complex, bools) raise :class:`ValueError`.

Observation space
-----------------
Flat ``Box(float32)``:

=========================  ===================================  ====================
part                       content                              bounds
=========================  ===================================  ====================
agent (4)                  x, y, vx, vy                         [0, W]×[0, H], ±2·max_speed
held (1, gripper only)     1 while holding a block, else 0      [0, 1]
blocks (4 per block)       x, y, cos θ, sin θ                   [0, W]×[0, H], [-1, 1]
targets (2 per block,      centre of the block's target region  [0, W]×[0, H]
``observe_targets``)
=========================  ===================================  ====================

:meth:`KitchenEnv.block_poses` returns the poses as an ``(n_blocks, 3)`` array (x, y, θ).

Dynamics
--------
As :mod:`worlds.four_rooms`: ``substeps`` pure ``space.step`` calls per step of
``dt = 0.1`` s.  Blocks: dynamic boxes of side ``block_size`` and mass
``block_mass``, Coulomb floor friction ``floor_friction·m`` (linear) and
``floor_friction·I`` (angular) through ``max_bias = 0`` pivot and gear joints to
the static body, so a pushed block stops when the push stops.  A block at rest
for 0.5 s sleeps (pymunk skips it until something awake touches it), so resting
blocks cost nothing; the agent never sleeps.  Contacts are inelastic;
block–wall and block–block friction coefficient 0.25, agent contacts
frictionless.  The grip joints' force is ``4·accel·min(1, block_mass)`` (the agent's
mass is 1), so a light held block is never accelerated harder than one of the
agent's mass.

Containment: the agent obeys the rules of :mod:`worlds.four_rooms` (checked at
construction) and sinks at most ``penetration_tolerance(max_speed, h)`` into a wall
(``h = dt/substeps``); blocks sink at most
``block_penetration_tolerance(max_speed, h) = 2·max_speed·h + 2·slop``, which must
be ≤ a quarter of ``block_size`` (so a block's centre never reaches a wall);
``block_mass`` must lie in ``MASS_RANGE = [0.01, 100]`` and
``floor_friction·h ≤ 8·max_speed``.  A broken rule raises
:class:`~worlds.physics.PhysicsError` (a ``ValueError``) naming the parameter, its
value and the allowed range.

Rewards
-------
``reward="sparse"`` (default): 1 when every block lies in its target region (and
none is held), else 0.
``reward="dense"``: the sparse reward plus ``shaping·(Φ(s') − Φ(s))`` with
``Φ = −Σ_i ‖b_i − t_i‖ − ½·min_{i unplaced} ‖p − b_i‖`` (block ``i`` at ``b_i``,
its target's centre ``t_i``, the agent at ``p``; straight-line distances).

Starting state
--------------
The agent starts in the layout's ``S`` cell (else a random free cell) at rest;
blocks start at rest in distinct random free cells outside every target region
and away from the agent's cell, centred with a jitter of ±0.05 (less for blocks
above side 0.6, so that the block lies inside its own cell) and a uniformly random
angle (a block of side ≤ 0.7 fits its cell at any angle): agent, blocks and walls
never overlap at reset.  ``start``/``block_cells`` (or
``reset(options={"start": ..., "blocks": [...]})``) fix them; a start cell that is
one of the block cells is refused with a ``ValueError`` (never resampled).  Reset rebuilds the
space, so a seed gives identical trajectories.

Episode end
-----------
terminated: every block lies in its target region (all four corners inside the
region's cells) and none is held.  truncated: after ``max_episode_steps`` (default 1000).

Arguments
---------
``layout`` (default :data:`KITCHEN`), ``n_blocks`` (3), ``block_size`` (0.6, or
one per block), ``block_mass`` (1.0, or one per block), ``targets`` (region name
-> layout letter, default ``{"sink": "s", "shelf": "h", "bin": "b"}``),
``assignment`` (target name per block; default the targets in turn), ``gripper``
(False), ``grasp_margin`` (0.05), ``start``, ``block_cells``, ``action_type``,
``reward``, ``shaping`` (1.0), ``floor_friction`` (2.0), ``max_episode_steps``,
``substeps`` (10), ``dt`` (0.1), ``max_speed`` (2.0), ``radius`` (0.25),
``max_force`` (10), ``accel`` (20), ``friction`` (2), ``observe_targets`` (True),
``render_mode``, ``render_size`` (256).  Ranges: ``block_size`` in
``[4·block_penetration_tolerance, 0.7]``, ``block_mass`` in ``[0.01, 100]``,
``grasp_margin`` in ``(0, 0.5]``, the disk's parameters as in :mod:`worlds.four_rooms`;
invalid values (non-real types included) raise a ``ValueError`` naming the parameter.

Rendering
---------
As :mod:`worlds.four_rooms`: ``rgb_array`` frames with the target regions tinted
and labelled, blocks in their target's colour, a white dot on the agent while it
holds a block; ``set_overlay(path=..., text=...)``; ``"human"`` via pygame.

Version history
---------------
* v0: initial version.
* v0 (hardened): the containment rules (disk as in the four rooms; block size, mass and
  floor-friction bounds) are checked; the grip force is scaled to light blocks; the reset
  jitter keeps large blocks inside their cells and a start on a block cell is refused;
  non-real actions and parameters raise ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymunk
from gymnasium import spaces

from . import physics
from .validation import check_options, declare, flag, integer, real
from .layout import Cell, Layout, LayoutError

KITCHEN_TEXT = """\
############
#ss......hh#
#ss......hh#
#..........#
#...####...#
#..........#
#.....S....#
#bb........#
#bb........#
############"""

KITCHEN = Layout.from_string(KITCHEN_TEXT)
"""The default kitchen: 10 × 12 with an island counter; sink ``s``, shelf ``h``, bin ``b``, start ``S``."""

TARGETS: dict[str, str] = {"sink": "s", "shelf": "h", "bin": "b"}
"""Default target regions: name -> layout letter."""

SLEEP_TIME = 0.5
"""Seconds at rest after which a block sleeps (skipped by the solver until touched)."""

_HELD_GROUP = 1  # shape-filter group of the agent and the block it holds (no collisions inside a group)


def obs_layout(n_blocks: int, gripper: bool) -> tuple[int, int]:
    """``(first block index, first target index)`` in the kitchen observation (module docstring)."""
    b0 = 5 if gripper else 4
    return b0, b0 + 4 * n_blocks


MASS_RANGE = (0.01, 100.0)
"""Allowed block masses, relative to the agent's mass 1 (the range the containment tests cover)."""


def _per_block(name: str, value: float | Sequence[float], n: int) -> list[float]:
    if np.isscalar(value):
        values = [physics.check_real(name, value)] * n
    else:
        try:
            values = [physics.check_real(f"{name}[{i}]", v) for i, v in enumerate(value)]
        except TypeError:
            raise ValueError(f"{name} must be a number or one number per block, got {value!r}") from None
    if len(values) != n:
        raise ValueError(f"{name} needs one value per block ({n}), got {len(values)}")
    for v in values:
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} values must be finite and > 0, got {v!r}")
    return values


class KitchenEnv(physics.DiskWorld):
    """Kitchen with pushable blocks and target regions (see the module docstring for the full reference)."""

    window_title = "Skillworks kitchen"

    @declare(**physics.disk_parameters(), n_blocks=integer(ge=1, le=64), gripper=flag(),
             grasp_margin=real(gt=0, le=0.5), floor_friction=real(gt=0), observe_targets=flag())
    def __init__(
        self,
        layout: Layout = KITCHEN,
        n_blocks: int = 3,
        block_size: float | Sequence[float] = 0.6,
        block_mass: float | Sequence[float] = 1.0,
        targets: Mapping[str, str] = TARGETS,
        assignment: Sequence[str] | None = None,
        gripper: bool = False,
        grasp_margin: float = 0.05,
        start: Cell | str | int | None = None,
        block_cells: Sequence[Cell] | None = None,
        action_type: str = "velocity",
        reward: str = "sparse",
        shaping: float = 1.0,
        floor_friction: float = 2.0,
        max_episode_steps: int = 1000,
        substeps: int = 10,
        dt: float = 0.1,
        max_speed: float = 2.0,
        radius: float = 0.25,
        max_force: float = 10.0,
        accel: float = 20.0,
        friction: float = 2.0,
        observe_targets: bool = True,
        render_mode: str | None = None,
        render_size: int = 256,
    ):
        self._init_disk(
            layout, action_type, reward, shaping, max_episode_steps, substeps, dt, max_speed, radius,
            max_force, accel, friction, render_mode, render_size,
        )
        h = self.dt / self.substeps
        # floor friction is a joint to rest: like the drive joint it may change a block's speed by ≤ 4·(2·max_speed) a substep
        physics.check_joint_accel("floor_friction", floor_friction, 2.0 * self.max_speed, h)
        n = n_blocks
        self.block_sizes = _per_block("block_size", block_size, n)
        self.block_masses = _per_block("block_mass", block_mass, n)
        self._half = np.asarray(self.block_sizes) / 2
        # containment of blocks: the documented block penetration 2·max_speed·h + 2·slop is at most a quarter
        # of the side (half the half side), so a block's centre never reaches a wall box
        min_size = 4.0 * physics.block_penetration_tolerance(self.max_speed, h)
        for s in self.block_sizes:
            if s > 0.7:
                raise ValueError(f"block_size must be ≤ 0.7 so a block fits a one-cell gap at any angle, got {s}")
            if s < min_size:
                raise physics.PhysicsError(
                    f"block_size = {s} is below 4·block_penetration_tolerance(max_speed, dt/substeps) = {min_size:.4g} "
                    f"(max_speed = {self.max_speed}, substep {h:.4g}): allowed [{min_size:.4g}, 0.7]; "
                    "raise block_size or substeps, or lower max_speed"
                )
        lo, hi = MASS_RANGE
        for m in self.block_masses:
            if not lo <= m <= hi:
                raise physics.PhysicsError(
                    f"block_mass = {m} is outside [{lo}, {hi}] (relative to the agent's mass 1): the contact solver "
                    "cannot contain blocks much lighter or heavier than the agent"
                )

        # target regions
        if not targets:
            raise ValueError("targets must name at least one region")
        self.target_names = list(targets)
        self.target_cells: dict[str, tuple[Cell, ...]] = {}
        for name, letter in targets.items():
            if letter not in layout.named:
                raise LayoutError(f"target {name!r}: the layout has no cell marked {letter!r} (named: {sorted(layout.named)})")
            self.target_cells[name] = layout.named[letter]
        if assignment is None:
            assignment = [self.target_names[i % len(self.target_names)] for i in range(n)]
        assignment = list(assignment)
        if len(assignment) != n:
            raise ValueError(f"assignment needs one target per block ({n}), got {len(assignment)}")
        for a in assignment:
            if a not in self.target_cells:
                raise ValueError(f"assignment names unknown target {a!r} (targets: {self.target_names})")
        self.assignment = assignment
        H, W = layout.height, layout.width
        self._target_masks = np.zeros((len(self.target_names), H, W), dtype=bool)
        for k, name in enumerate(self.target_names):
            for r, c in self.target_cells[name]:
                self._target_masks[k, r, c] = True
        self._block_target = [self.target_names.index(a) for a in assignment]
        self._block_target_arr = np.asarray(self._block_target)[:, None]
        self.target_centers = np.array(
            [np.mean([physics.cell_center(layout, c) for c in self.target_cells[a]], axis=0) for a in assignment]
        )
        self._in_target = set()
        for name in self.target_names:
            self._in_target.update(self.target_cells[name])
        self._spawn_cells = [c for c in layout.cells if c not in self._in_target]

        self.n_blocks = n
        self.gripper = gripper
        self.grasp_margin = float(grasp_margin)
        self.floor_friction = float(floor_friction)
        self.observe_targets = bool(observe_targets)

        if start is None and "S" in layout.named:
            start = "S"
        self._default_start = None if start is None else self._layout_cell("start", start)
        self._default_blocks = None if block_cells is None else self._check_block_cells(block_cells, self._default_start)

        v = 2.0 * self.max_speed
        low = [0.0, 0.0, -v, -v] + ([0.0] if self.gripper else []) + [0.0, 0.0, -1.0, -1.0] * n
        high = [W, H, v, v] + ([1.0] if self.gripper else []) + [W, H, 1.0, 1.0] * n
        if self.observe_targets:
            low += [0.0, 0.0] * n
            high += [W, H] * n
        self.observation_space = spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
        self._act_dim = 3 if self.gripper else 2
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._act_dim,), dtype=np.float32)
        self._target_list = self.target_centers.reshape(-1).tolist()

        cells = self._spawn_cells[: n + 1]
        if len(cells) < n + 1:
            raise ValueError(f"the layout has {len(self._spawn_cells)} free cells outside the targets, need {n + 1}")
        self._build(physics.cell_center(layout, cells[0]), [(*physics.cell_center(layout, c), 0.0) for c in cells[1:]])

    def block_poses(self) -> np.ndarray:
        """``(n_blocks, 3)`` array of block poses ``(x, y, θ)``."""
        return np.array(physics.body_poses(self._block_bodies)).reshape(-1, 3)

    def blocks_in_target(self) -> np.ndarray:
        """Boolean per block: all four corners lie in the cells of its target region."""
        p = self.block_poses()
        return self._corners_in_target(p[:, 0], p[:, 1], p[:, 2])

    def block_target_masks(self) -> np.ndarray:
        """``(n_blocks, H, W)`` booleans: the layout cells of block ``i``'s target region (a copy)."""
        return self._target_masks[self._block_target]

    @property
    def spawn_cells(self) -> list[Cell]:
        """The free cells outside every target region (where the agent and the blocks may start)."""
        return list(self._spawn_cells)

    @property
    def held(self) -> int | None:
        """Index of the block held by the gripper, or ``None``."""
        return self._held

    # ------------------------------------------------------------ setup
    def _check_block_cells(self, block_cells: Sequence[Cell], start: Cell | None) -> list[Cell]:
        if isinstance(block_cells, (str, bytes)) or not isinstance(block_cells, Sequence):
            raise ValueError(f"block_cells must be a sequence of one cell per block, got {block_cells!r}")
        cells = [self._layout_cell(f"block cell {i}", c) for i, c in enumerate(block_cells)]
        if len(cells) != self.n_blocks:
            raise ValueError(f"block_cells needs one cell per block ({self.n_blocks}), got {len(cells)}")
        if len(set(cells)) != len(cells):
            raise ValueError(f"block_cells must be distinct, got {cells}")
        if start is not None and start in cells:
            raise ValueError(f"block cell {start} is the agent's start cell")
        return cells

    def _build(self, agent_xy: Sequence[float], block_poses: Sequence[tuple[float, float, float]]) -> None:
        space = self._new_space(sleep_time=SLEEP_TIME)
        self._add_agent(space, agent_xy)
        self.agent.shape.filter = pymunk.ShapeFilter(group=_HELD_GROUP)
        self.blocks = [
            physics.add_block(self.space, (x, y), (s, s), m, angle=a, floor_friction=self.floor_friction)
            for (x, y, a), s, m in zip(block_poses, self.block_sizes, self.block_masses)
        ]
        self._block_bodies = [b.body for b in self.blocks]
        self._friction_limits = [(j[0].max_force, j[1].max_force) for j in (b.friction_joints for b in self.blocks)]
        self._held: int | None = None
        self._grip_joints: tuple = ()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = check_options(options, ("start", "blocks"), "KitchenEnv.reset")
        rng = self.np_random
        start = self._layout_cell("start", options["start"]) if options.get("start") is not None else self._default_start
        if options.get("blocks") is not None:
            cells = self._check_block_cells(options["blocks"], start)
        else:
            cells = self._default_blocks
            if cells is not None and start in cells:  # refused, not resampled: the caller asked for both
                raise ValueError(f"reset start {start} is one of the block cells {cells}")
        if start is None:
            pool = [c for c in self.layout.cells if cells is None or c not in cells]
            start = pool[int(rng.integers(len(pool)))]
        if cells is None:
            ar, ac = start
            pool = [c for c in self._spawn_cells if abs(c[0] - ar) + abs(c[1] - ac) > 1]
            if len(pool) < self.n_blocks:
                raise ValueError(f"only {len(pool)} free cells away from the agent and the targets for {self.n_blocks} blocks")
            cells = [pool[i] for i in rng.choice(len(pool), size=self.n_blocks, replace=False)]
        poses = []
        for c, size in zip(cells, self.block_sizes):
            # the jitter keeps the block (at any angle) inside its own cell: agent and blocks never overlap at reset
            j = min(0.05, max(0.0, (0.5 - size / math.sqrt(2)) / math.sqrt(2) - 1e-6))
            x, y = self.cell_center(c)
            jx, jy = rng.uniform(-j, j, size=2)
            poses.append((x + float(jx), y + float(jy), float(rng.uniform(0, 2 * math.pi))))
        self._build(self.cell_center(start), poses)
        self._steps = 0
        self._phi = self._potential() if self.reward_type == "dense" else 0.0
        if self.render_mode == "human":
            self.render()
        return self._obs(), {"is_success": False}

    # ------------------------------------------------------------ gripper
    def _touching_block(self) -> int | None:
        p = self.agent.body.position
        best, best_d = None, self.radius + self.grasp_margin
        for i, b in enumerate(self.blocks):
            d = b.shape.point_query(p).distance
            if d <= best_d:
                best, best_d = i, d
        return best

    def _grasp(self, i: int) -> None:
        agent, block = self.agent.body, self.blocks[i]
        pin = pymunk.PivotJoint(agent, block.body, agent.position)
        gear = pymunk.GearJoint(agent, block.body, block.body.angle - agent.angle, 1.0)
        # the grip's force is scaled to the lighter of agent and block, so it never accelerates a light block
        # harder than a block of the agent's mass (which would squeeze it through walls)
        grip = 4.0 * self.agent.joint.max_force * min(1.0, self.block_masses[i] / self.agent.mass)
        for j in (pin, gear):
            j.max_force = grip
            j.max_bias = self.max_speed
        self.space.add(pin, gear)
        block.set_floor_friction(False, *self._friction_limits[i])
        block.shape.filter = pymunk.ShapeFilter(group=_HELD_GROUP)
        self._grip_joints = (pin, gear)
        self._held = i

    def _release(self) -> None:
        i = self._held
        self.space.remove(*self._grip_joints)
        block = self.blocks[i]
        block.set_floor_friction(True, *self._friction_limits[i])
        block.shape.filter = pymunk.ShapeFilter()
        self._grip_joints = ()
        self._held = None

    # ------------------------------------------------------------ step
    def _corners_in_target(self, x: np.ndarray, y: np.ndarray, angle: np.ndarray) -> np.ndarray:
        corners = physics.box_corners(x, y, np.cos(angle), np.sin(angle), self._half, self._half)
        cells = physics.cells_of(self.layout, corners)
        rows = np.clip(cells[..., 0], 0, self.layout.height - 1)
        cols = np.clip(cells[..., 1], 0, self.layout.width - 1)
        return self._target_masks[self._block_target_arr, rows, cols].all(axis=1)

    def _success(self, poses: list[float]) -> bool:
        """Every block in its target (flat ``poses`` from :func:`physics.body_poses`) and none held."""
        if self._held is not None:
            return False  # a held block is lifted, not placed
        masks, top = self._target_masks, self.layout.height - 1
        for i, k in enumerate(self._block_target):
            if not masks[k, top - math.floor(poses[3 * i + 1]), math.floor(poses[3 * i])]:
                return False  # cheap test on the centre first
        p = np.asarray(poses).reshape(-1, 3)
        return bool(self._corners_in_target(p[:, 0], p[:, 1], p[:, 2]).all())

    def _potential(self) -> float:
        p = self.block_poses()[:, :2]
        d = np.linalg.norm(p - self.target_centers, axis=1)
        placed = self.blocks_in_target()
        agent = np.asarray(self.agent.body.position)
        reach = np.linalg.norm(p[~placed] - agent, axis=1).min() if not placed.all() else 0.0
        return float(-d.sum() - 0.5 * reach)

    def _obs(self, poses: list[float] | None = None) -> np.ndarray:
        vals = list(self.agent.state())
        if self.gripper:
            vals.append(0.0 if self._held is None else 1.0)
        cos, sin = math.cos, math.sin
        if poses is None:
            poses = physics.body_poses(self._block_bodies)
        for i in range(0, len(poses), 3):
            a = poses[i + 2]
            vals += (poses[i], poses[i + 1], cos(a), sin(a))
        if self.observe_targets:
            vals += self._target_list
        return np.array(vals, dtype=np.float32)

    def step(self, action):
        a = physics.check_action(action, self._act_dim)
        ax, ay = a[0], a[1]
        if self.gripper:
            if a[2] > 0.0:
                if self._held is None:
                    i = self._touching_block()
                    if i is not None:
                        self._grasp(i)
            elif self._held is not None:
                self._release()
        self._command_and_simulate(ax, ay)
        poses = physics.body_poses(self._block_bodies)
        terminated = self._success(poses)
        reward = 1.0 if terminated else 0.0
        if self.reward_type == "dense":
            phi = self._potential()
            reward += self.shaping * (phi - self._phi)
            self._phi = phi
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps and not terminated
        if self.render_mode == "human":
            self.render()
        return self._obs(poses), reward, terminated, truncated, {"is_success": terminated}

    # ------------------------------------------------------------ rendering
    def _frame(self) -> np.ndarray:
        from .render import AGENT, PALETTE, Renderer

        if self._renderer is None:
            regions = {name: (self.target_cells[name], PALETTE[k % len(PALETTE)]) for k, name in enumerate(self.target_names)}
            self._renderer = Renderer(self.layout, self.render_size, regions)
        boxes = []
        for b, s, k in zip(self.blocks, self.block_sizes, self._block_target):
            x, y = b.body.position
            boxes.append((x, y, b.body.angle, s / 2, s / 2, PALETTE[k % len(PALETTE)]))
        x, y = self.agent.body.position
        disks = [(x, y, self.radius, AGENT)]
        if self._held is not None:
            disks.append((x, y, 0.4 * self.radius, (250, 250, 250)))
        return self._renderer.frame(disks=disks, boxes=boxes, path=self._overlay.get("path"), text=self._overlay.get("text"))
