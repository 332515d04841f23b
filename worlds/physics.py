"""Pymunk building blocks shared by the continuous worlds (FourRooms, Kitchen).

The frame is y-up, one layout cell = 1.0 world unit; the layout's geometry in it (cells
<-> positions, wall boxes, penetration depths) is :mod:`worlds.geometry`, whose names
are re-exported here.

What is built here (and why it does not leak through walls)
-----------------------------------------------------------
* Walls: the boxes of :func:`~worlds.geometry.wall_rects` (wall cells merged into
  maximal rectangles, plus a one-cell frame around the map) become static pymunk
  boxes (:func:`add_walls`).  The thinnest wall is one cell: ``WALL_THICKNESS = 1.0``.
* Agent: a dynamic disk of infinite moment driven through a ``PivotJoint`` to a
  kinematic control body with ``max_bias = 0`` (the joint corrects velocity
  only, never position) and a bounded ``max_force`` (bounded acceleration).
  The control is set once per env step; the inner loop is pure ``space.step``.
  Its ``velocity_func`` caps the speed at ``vmax`` every substep.  The
  containment rules (:func:`check_containment`, checked at construction, each
  error naming the parameter, its value and the bound) are
  ``vmax·dt ≤ 0.5·(radius + WALL_THICKNESS/2)`` (a substep never moves the disk by
  more than half of what separates its centre from the far side of the thinnest
  wall), ``penetration_tolerance(vmax, dt) = vmax·dt + 2·slop ≤ radius/2`` (the
  disk's centre stays outside every wall box, so seams between merged boxes
  cannot catch it) and ``accel·dt ≤ 4·vmax`` (``JOINT_ACCEL_FACTOR``: the drive joint
  cannot out-push the contact solver).  (Pymunk applies joint and contact
  impulses after ``velocity_func``, so the velocity read after a step may exceed
  ``vmax`` by a few percent when a block shoves the agent, and the next
  position update uses that velocity — still far inside the bound.)  The body
  velocity is never overwritten from outside, and the agent is never kinematic.
* Blocks: dynamic boxes resting on the floor.  Top-down (Coulomb) friction is a
  ``PivotJoint`` + ``GearJoint`` to the static body with ``max_bias = 0`` and
  ``max_force`` = μ·m (linear) and μ·I (angular): a block slides only while
  pushed and comes to rest when released.  With ``make_space(sleep_time=…)``
  resting blocks sleep and cost nothing until touched.
* A small ``collision_slop`` (``COLLISION_SLOP``) at unit scale; contacts are
  inelastic.  Penetration stays within :func:`penetration_tolerance`.
* :class:`DiskWorld`: the gymnasium base of the disk worlds (parameter checks,
  cell helpers, the command-then-substeps step, rendering hooks).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk

from .geometry import (WALL_THICKNESS, Rect, box_corners, cell_center, cell_of, cells_of, disk_rect_penetration,
                       free_mask, hallway_of, polygon_rect_penetration, room_of, wall_rects)
from .layout import Cell, Layout, LayoutError
from .render import FrameRendering
from .validation import LIMITS, choice, integer, optional, real

__all__ = [
    "AGENT_FRICTION", "BLOCK_FRICTION", "COLLISION_SLOP", "FAST", "IDLE_SPEED", "WALL_FRICTION", "WALL_THICKNESS",
    "Agent", "Block", "DiskWorld", "PhysicsError", "Rect", "add_block", "add_walls", "block_penetration_tolerance",
    "body_poses", "box_corners", "cell_center", "cell_of", "cells_of", "check_action", "check_containment",
    "check_joint_accel", "check_real", "check_speed_bound", "JOINT_ACCEL_FACTOR",
    "disk_rect_penetration", "free_mask", "hallway_of", "make_space", "penetration_tolerance",
    "polygon_rect_penetration", "room_of", "wall_rects",
]

try:  # pymunk's own cffi bindings, for the hot loop (see Agent); pymunk's public API otherwise
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib

    FAST = hasattr(_lib, "cpBodySetVelocityUpdateFunc") and hasattr(_lib, "cpBodyGetVelocity")
except ImportError:  # pragma: no cover - depends on pymunk's internals
    _ffi = _lib = None
    FAST = False

COLLISION_SLOP = 0.002
"""Allowed overlap between shapes before pymunk pushes them apart (world units)."""


def penetration_tolerance(vmax: float, dt: float) -> float:
    """Documented bound on how deep a shape moving at most ``vmax`` sinks into a wall: ``vmax·dt + 2·slop``.

    Pymunk detects a contact after the substep that made it, so a shape may
    overlap a wall by one substep's travel (plus the slop) before the solver
    stops it and pushes it back out; 0.024 units for the defaults (2 units/s, 10 ms).
    """
    return vmax * dt + 2 * COLLISION_SLOP


def block_penetration_tolerance(vmax: float, dt: float) -> float:
    """Documented bound for blocks pushed by an agent of speed ``vmax``: ``penetration_tolerance(2·vmax, dt)``.

    A pushed block can spin, so its corners may move at up to about twice the
    agent's speed; 0.044 units for the defaults.
    """
    return penetration_tolerance(2.0 * vmax, dt)


IDLE_SPEED = 1e-3
"""Speed (units/s) below which a body counts as at rest for sleeping."""

WALL_FRICTION = 0.5
AGENT_FRICTION = 0.0
BLOCK_FRICTION = 0.5


class PhysicsError(ValueError):
    """Invalid physical parameter (names the parameter and the bound it breaks)."""


# ---------------------------------------------------------------- space and walls
def add_walls(space: pymunk.Space, rects: Sequence[Rect], friction: float = WALL_FRICTION) -> list[pymunk.Poly]:
    """Add one static box per rectangle to ``space`` (on its static body)."""
    shapes = []
    for x0, y0, x1, y1 in rects:
        box = pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], radius=0.0)
        box.friction = friction
        box.elasticity = 0.0
        shapes.append(box)
    space.add(*shapes)
    return shapes


def make_space(iterations: int = 10, sleep_time: float | None = None) -> pymunk.Space:
    """A top-down space: no gravity, no damping, small collision slop.

    ``sleep_time``: bodies at rest (speed below ``IDLE_SPEED``) that long are put
    to sleep and skipped by the solver until something awake touches them — resting
    blocks then cost nothing.  The agent never sleeps (its joint ties it to a
    kinematic body).
    """
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.damping = 1.0
    space.iterations = iterations
    space.collision_slop = COLLISION_SLOP
    if sleep_time is not None:
        space.sleep_time_threshold = _positive("sleep_time", sleep_time)
        space.idle_speed_threshold = IDLE_SPEED
    return space


def check_speed_bound(vmax: float, dt: float, radius: float) -> None:
    """Raise :class:`PhysicsError` unless the two speed rules of the disk hold (the message names the one broken).

    * tunnelling: ``vmax·dt ≤ 0.5·(radius + WALL_THICKNESS/2)``;
    * containment: ``penetration_tolerance(vmax, dt) = vmax·dt + 2·COLLISION_SLOP ≤ radius/2``, so the
      documented penetration depth is at most half the radius and the centre never enters a wall box.
    """
    limit = 0.5 * (radius + WALL_THICKNESS / 2)
    if not vmax * dt <= limit * _REL:
        raise PhysicsError(
            f"max_speed·substep_dt = {vmax}·{dt:.4g} = {vmax * dt:.4g} exceeds 0.5·(radius + wall/2) = {limit:.4g}: "
            "lower max_speed or raise substeps"
        )
    tol = penetration_tolerance(vmax, dt)
    if not tol <= 0.5 * radius * _REL:
        top = max(0.5 * radius - 2 * COLLISION_SLOP, 0.0) / dt
        raise PhysicsError(
            f"max_speed = {vmax} with substep_dt = {dt:.4g} and radius = {radius}: penetration bound "
            f"max_speed·substep_dt + 2·slop = {tol:.4g} exceeds radius/2 = {0.5 * radius:.4g} "
            f"(allowed max_speed ≤ {top:.4g} here): lower max_speed, raise substeps or raise radius"
        )


JOINT_ACCEL_FACTOR = 4.0
"""A drive joint's acceleration (force per unit mass) may change the speed by at most this many ``vmax`` a substep."""

_REL = 1.0 + 1e-9  # the rules accept their own bound despite float rounding (e.g. accel = factor·vmax/dt)


def check_joint_accel(name: str, accel: float, vmax: float, dt: float) -> None:
    """Raise :class:`PhysicsError` unless ``accel·dt ≤ JOINT_ACCEL_FACTOR·vmax``.

    A drive joint much stiffer than that out-pushes the iterative contact solver and the disk sinks into a wall
    past :func:`penetration_tolerance` (measured: 5·vmax stays inside the bound, 10·vmax does not).
    """
    top = JOINT_ACCEL_FACTOR * vmax
    if not accel * dt <= top * _REL:
        raise PhysicsError(
            f"{name} = {accel} (per unit mass) with substep_dt = {dt:.4g}: {name}·substep_dt = {accel * dt:.4g} "
            f"exceeds {JOINT_ACCEL_FACTOR:g}·max_speed = {top:.4g} (allowed {name} ≤ {top / dt:.4g}): "
            f"lower {name} or raise substeps"
        )


def check_containment(vmax: float, dt: float, radius: float, drive_accel: float | None = None,
                      drive_name: str = "accel") -> None:
    """All containment rules of a disk of ``radius`` capped at ``vmax`` with substep ``dt`` (see the module docstring)."""
    check_speed_bound(vmax, dt, radius)
    if drive_accel is not None:
        check_joint_accel(drive_name, drive_accel, vmax, dt)


def check_real(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite real number (not a bool, string or complex), else :class:`PhysicsError`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PhysicsError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise PhysicsError(f"{name} must be finite, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    value = check_real(name, value)
    if not value > 0:
        raise PhysicsError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def check_action(action: Any, dim: int) -> list[float]:
    """Return ``action`` as ``dim`` floats in ``[-1, 1]``; otherwise raise ValueError naming the fault."""
    if action.__class__ is np.ndarray and action.shape == (dim,) and action.dtype.kind == "f":
        values = action.tolist()  # the common case, without a copy
    else:
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action must be a numeric array of shape ({dim},), got {action!r}") from err
        if a.dtype.kind not in "iuf":  # strings, complex, bools and objects are refused, not converted
            raise ValueError(
                f"action must be a numeric array of shape ({dim},) of real numbers, got {action!r} (dtype {a.dtype})"
            )
        a = a.astype(np.float64)
        if a.shape != (dim,):
            raise ValueError(f"action must have shape ({dim},), got shape {a.shape}")
        values = a.tolist()
    for v in values:
        if not -1.0 <= v <= 1.0:
            _bad_value(values)
    return values


def _bad_value(values: list) -> None:
    for i, v in enumerate(values):
        if isinstance(v, (bool, complex)) or not isinstance(v, (int, float)):
            raise ValueError(f"action[{i}] = {v!r} is not a real number")
        if not -1.0 <= v <= 1.0:
            what = "is NaN" if math.isnan(v) else ("is infinite" if math.isinf(v) else "is outside [-1, 1]")
            raise ValueError(f"action[{i}] = {v!r} {what}")


# ---------------------------------------------------------------- agent
def _set_body_velocity(body: pymunk.Body, v: tuple[float, float]) -> None:
    body.velocity = v


class Agent:
    """A dynamic disk driven through a ``PivotJoint`` to a kinematic control body.

    ``velocity`` drive: the control body moves at the commanded velocity and the
    joint (``max_bias = 0``, ``max_force = mass·accel``) pulls the disk's velocity
    towards it.  ``force`` drive: the control body is at rest, so the joint is a
    Coulomb friction of ``mass·friction``; the commanded force ``F`` is applied
    in the velocity update as ``v ← v + F/m·dt``.  In both drives the velocity
    update then caps ``‖v‖ ≤ vmax``.

    The velocity update is installed as Chipmunk's velocity function of the body.
    Where pymunk's own cffi bindings are importable (``FAST``) it is registered
    with them directly, which skips pymunk's per-call wrapping (about 2.5× cheaper
    per substep, measured); otherwise through ``Body.velocity_func``.  Both run
    the same arithmetic and give bit-identical trajectories (tested).
    """

    def __init__(
        self,
        space: pymunk.Space,
        position: Sequence[float],
        radius: float,
        mass: float,
        vmax: float,
        dt: float,
        drive: str = "velocity",
        accel: float = 20.0,
        friction: float = 2.0,
        fast: bool | None = None,
    ):
        self.radius = _positive("agent radius", radius)
        self.mass = _positive("agent mass", mass)
        self.vmax = _positive("max_speed", vmax)
        check_speed_bound(self.vmax, dt, self.radius)
        if drive not in ("velocity", "force"):
            raise PhysicsError(f"drive must be 'velocity' or 'force', got {drive!r}")
        self.drive = drive
        self.fast = FAST if fast is None else bool(fast and FAST)
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = tuple(position)
        self.body = pymunk.Body(self.mass, math.inf)
        self.body.position = tuple(position)
        self.shape = pymunk.Circle(self.body, self.radius)
        self.shape.friction = AGENT_FRICTION
        self.shape.elasticity = 0.0
        self.joint = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        self.joint.max_bias = 0.0
        joint_accel, joint_name = (accel, "accel") if drive == "velocity" else (friction, "friction")
        joint_accel = _positive(joint_name, joint_accel)
        check_joint_accel(joint_name, joint_accel, self.vmax, dt)
        self.joint.max_force = self.mass * joint_accel
        self._accel = [0.0, 0.0]
        self._install_velocity_update()
        space.add(self.control, self.body, self.shape, self.joint)

    def _install_velocity_update(self) -> None:
        """Top-down world, no gravity or damping: ``v += a·dt`` (force drive), then ``‖v‖ ≤ vmax``.

        The velocity drive sets no force (``a = 0``) and pymunk applies joint and
        contact impulses to the velocity directly, so there the update only caps
        the speed, writing the velocity only when the cap bites.
        """
        public = self._velocity_update(lambda body: body.velocity, _set_body_velocity)
        if self.fast:
            fast = self._velocity_update(_lib.cpBodyGetVelocity, _lib.cpBodySetVelocity)
            self._c_update = _ffi.callback("void(cpBody *, cpVect, cpFloat, cpFloat)", fast)
            _lib.cpBodySetVelocityUpdateFunc(self.body._body, self._c_update)
            self._ptr, self._control_ptr = self.body._body, self.control._body
            # what ``body.velocity_func`` reports, and what pymunk's copy/pickle re-installs in a copy
            self.body._velocity_func = public
        else:
            self.body.velocity_func = public

    def _velocity_update(self, get, put):
        """The update as a function ``(body, gravity, damping, dt)``; ``get``/``put`` read and write the velocity."""
        vmax = self.vmax
        v2max = vmax * vmax
        accel = self._accel
        sqrt = math.sqrt

        if self.drive == "velocity":

            def update(body, gravity, damping, dt):
                v = get(body)
                vx, vy = v.x, v.y
                s2 = vx * vx + vy * vy
                if s2 > v2max:
                    k = vmax / sqrt(s2)
                    put(body, (vx * k, vy * k))

        else:

            def update(body, gravity, damping, dt):
                v = get(body)
                vx = v.x + accel[0] * dt
                vy = v.y + accel[1] * dt
                s2 = vx * vx + vy * vy
                if s2 > v2max:
                    k = vmax / sqrt(s2)
                    vx *= k
                    vy *= k
                put(body, (vx, vy))

        return update

    def state(self) -> tuple[float, float, float, float]:
        """``(x, y, vx, vy)`` of the disk."""
        if self.fast:
            p, v = _lib.cpBodyGetPosition(self._ptr), _lib.cpBodyGetVelocity(self._ptr)
            return p.x, p.y, v.x, v.y
        (x, y), (vx, vy) = self.body.position, self.body.velocity
        return x, y, vx, vy

    def command_velocity(self, vx: float, vy: float) -> None:
        """Set the control body's velocity, held until the next call.

        The control body's position is irrelevant: with ``max_bias = 0`` and both
        anchors at the bodies' centres the joint acts on relative velocity only.
        """
        if self.fast:
            _lib.cpBodySetVelocity(self._control_ptr, (vx, vy))
        else:
            self.control.velocity = (vx, vy)

    def command_force(self, fx: float, fy: float) -> None:
        """Apply force ``(fx, fy)`` on every substep until the next call."""
        self._accel[0] = fx / self.mass
        self._accel[1] = fy / self.mass


def body_poses(bodies: Sequence[pymunk.Body], fast: bool = True) -> list[float]:
    """Flat ``[x0, y0, θ0, x1, y1, θ1, …]`` of dynamic bodies (through pymunk's cffi bindings when available)."""
    out: list[float] = []
    if fast and FAST:
        gp, ga = _lib.cpBodyGetPosition, _lib.cpBodyGetAngle
        for b in bodies:
            ptr = b._body
            p = gp(ptr)
            out += (p.x, p.y, ga(ptr))
    else:
        for b in bodies:
            x, y = b.position
            out += (x, y, b.angle)
    return out


# ---------------------------------------------------------------- blocks
@dataclass
class Block:
    """A dynamic box with top-down friction joints to the static body."""

    body: pymunk.Body
    shape: pymunk.Poly
    friction_joints: tuple[pymunk.PivotJoint, pymunk.GearJoint]
    half_size: tuple[float, float]

    def set_floor_friction(self, on: bool, linear: float, angular: float) -> None:
        """Switch the floor friction on (``max_force`` μ·m, μ·I) or off (lifted, e.g. while carried)."""
        pivot, gear = self.friction_joints
        pivot.max_force = linear if on else 0.0
        gear.max_force = angular if on else 0.0


def add_block(
    space: pymunk.Space,
    position: Sequence[float],
    size: Sequence[float],
    mass: float,
    angle: float = 0.0,
    floor_friction: float = 2.0,
) -> Block:
    """Add a box of ``size = (width, height)`` resting on the floor with Coulomb friction ``floor_friction``·m."""
    w, h = _positive("block width", size[0]), _positive("block height", size[1])
    mass = _positive("block mass", mass)
    moment = pymunk.moment_for_box(mass, (w, h))
    body = pymunk.Body(mass, moment)
    body.position = tuple(position)
    body.angle = float(angle)
    shape = pymunk.Poly.create_box(body, (w, h), radius=0.0)
    shape.friction = BLOCK_FRICTION
    shape.elasticity = 0.0
    pivot = pymunk.PivotJoint(space.static_body, body, (0.0, 0.0), (0.0, 0.0))
    pivot.max_bias = 0.0
    pivot.max_force = mass * floor_friction
    gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
    gear.max_bias = 0.0
    gear.max_force = moment * floor_friction
    space.add(body, shape, pivot, gear)
    return Block(body, shape, (pivot, gear), (w / 2, h / 2))


def disk_parameters() -> dict[str, Any]:
    """The declared parameters (:func:`~worlds.validation.declare`) every disk world shares; its render modes are
    :class:`DiskWorld`'s ``metadata``.  Sizes are bounded by :data:`~worlds.validation.LIMITS`; the radius must
    let the disk pass a one-cell hallway and exceed the contact slop."""
    positive = real(gt=0)
    return dict(action_type=choice("velocity", "force"), reward=choice("sparse", "dense"), shaping=real(),
                max_episode_steps=integer(ge=1, le=LIMITS["horizon"]), substeps=integer(ge=1, le=LIMITS["substeps"]),
                dt=positive, max_speed=positive, radius=real(gt=4 * COLLISION_SLOP, lt=0.5), max_force=positive,
                accel=positive, friction=positive, render_mode=optional(choice(*DiskWorld.metadata["render_modes"])),
                render_size=integer(ge=16, le=4096))


# ---------------------------------------------------------------- the env base shared by the pymunk worlds
class DiskWorld(FrameRendering, gym.Env):
    """What FourRooms and Kitchen share: the disk agent's parameters, cell helpers, the step command, rendering.

    Subclasses call :meth:`_init_disk` first, build their space with
    :meth:`_new_space` + :meth:`_add_agent`, and implement ``_frame()``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def _init_disk(
        self,
        layout: Layout,
        action_type: str,
        reward: str,
        shaping: float,
        max_episode_steps: int,
        substeps: int,
        dt: float,
        max_speed: float,
        radius: float,
        max_force: float,
        accel: float,
        friction: float,
        render_mode: str | None,
        render_size: int,
    ) -> None:
        """Store the parameters every disk world has (declared by :data:`DISK_PARAMETERS`) after the containment
        rules, which tie several of them together, hold."""
        if not isinstance(layout, Layout):
            raise TypeError(f"layout must be a worlds.Layout, got {type(layout).__name__}")
        # the containment rules (see the module docstring); the drive joint is accel (velocity) or friction (force)
        check_containment(max_speed, dt / substeps, radius, accel if action_type == "velocity" else friction,
                          "accel" if action_type == "velocity" else "friction")
        self.layout = layout
        self.action_type = action_type
        self.reward_type = reward
        self.shaping = shaping
        self.max_episode_steps = max_episode_steps
        self.substeps = substeps
        self.dt = dt
        self.max_speed = max_speed
        self.radius = radius
        self.max_force = max_force
        self.accel = accel
        self.friction = friction
        self.render_mode = render_mode
        self.render_size = render_size
        self.wall_rects = wall_rects(layout)
        self._renderer = None
        self._window = None
        self._overlay: dict[str, Any] = {}

    # ------------------------------------------------------------ building
    def _new_space(self, sleep_time: float | None = None) -> pymunk.Space:
        space = make_space(sleep_time=sleep_time)
        add_walls(space, self.wall_rects)
        return space

    def _add_agent(self, space: pymunk.Space, position: Sequence[float]) -> Agent:
        """Add the disk; bind what :meth:`_command_and_simulate` and ``step`` use in the hot loop."""
        agent = Agent(
            space, position, self.radius, 1.0, self.max_speed, self.dt / self.substeps,
            drive=self.action_type, accel=self.accel, friction=self.friction,
        )
        self.space, self.agent = space, agent
        self._space_step = space.step
        self._state = agent.state
        self._substep_dt = self.dt / self.substeps
        self._substeps = range(self.substeps)
        self._command = agent.command_velocity if self.action_type == "velocity" else agent.command_force
        self._scale = self.max_speed if self.action_type == "velocity" else self.max_force
        return agent

    def _command_and_simulate(self, ax: float, ay: float) -> None:
        """Set the command (scaled onto the unit disk when ``‖a‖ > 1``) once, then ``substeps`` pure ``space.step`` calls."""
        n2 = ax * ax + ay * ay
        k = self._scale / math.sqrt(n2) if n2 > 1.0 else self._scale
        self._command(ax * k, ay * k)
        step, dt = self._space_step, self._substep_dt
        for _ in self._substeps:
            step(dt)

    # ------------------------------------------------------------ cells <-> positions
    def _layout_cell(self, name: str, spec: Any) -> Cell:
        """``layout.cell(spec)``, any malformed ``spec`` (wrong type too) reported as a ``LayoutError`` naming ``name``."""
        try:
            return self.layout.cell(spec)
        except LayoutError:
            raise
        except (TypeError, ValueError, KeyError, IndexError) as err:
            raise LayoutError(f"{name} must be a free (row, col) cell, a letter or a cell index, got {spec!r}") from err

    def cell_of(self, pos: Sequence[float]) -> Cell:
        """Layout cell ``(row, col)`` holding a continuous position."""
        return cell_of(self.layout, pos)

    def cell_center(self, cell: Cell) -> tuple[float, float]:
        """Centre of a layout cell in world units."""
        return cell_center(self.layout, cell)

    def room_of(self, pos: Sequence[float]) -> int | None:
        """Room index (``layout.rooms``) holding ``pos``; ``None`` in a hallway."""
        return room_of(self.layout, pos)

    def hallway_of(self, pos: Sequence[float]) -> Cell | None:
        """Hallway cell holding ``pos``, or ``None``."""
        return hallway_of(self.layout, pos)

    @property
    def agent_position(self) -> tuple[float, float]:
        """The disk's centre ``(x, y)``."""
        return self._state()[:2]

    # ------------------------------------------------------------ rendering
    def set_overlay(self, path: Sequence[Sequence[float]] | None = None, text: str | None = None) -> None:
        """Overlays drawn on every later frame: a polyline through world points and a label (``None`` clears)."""
        self._overlay = {"path": None if path is None else np.asarray(path, dtype=np.float64), "text": text}

