"""Worlds: layouts, the discrete gridworld and the pymunk worlds, registered with gymnasium.

``import worlds`` registers every world under the ``worlds/`` namespace, e.g.
``gymnasium.make("worlds/GridFourRooms-v0")``; ``gymnasium.make("worlds:worlds/…")``
imports this package first (needed by spawned vector-env workers).
"""

from gymnasium.envs.registration import register, registry

from .layout import Cell, Layout, LayoutError
from . import layouts

_WORLDS = {
    "worlds/GridFourRooms-v0": ("worlds.grid:GridWorld", None),
    "worlds/FourRooms-v0": ("worlds.four_rooms:FourRoomsEnv", None),
    "worlds/Kitchen-v0": ("worlds.kitchen:KitchenEnv", None),
    "worlds/KitchenOrder-v0": ("worlds.kitchen_tasks:KitchenOrderEnv", None),
    "worlds/Particle-v0": ("worlds.particle:ParticleEnv", None),
    "worlds/Pendulum-v0": ("worlds.pendulum:PendulumEnv", None),
    "worlds/CartPoleSwingUp-v0": ("worlds.cartpole_swingup:CartPoleSwingUpEnv", None),
}
for _id, (_entry, _steps) in _WORLDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=_steps)

__all__ = ["Cell", "Layout", "LayoutError", "layouts"]
