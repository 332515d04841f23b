"""``skillworks render WORLD``: one episode of a registered world, written as a GIF (or MP4).

The episode goes to ``<out>/episode.gif`` (``--format mp4`` needs ``imageio-ffmpeg``); the
default policy takes uniformly random actions (seeded by ``--seed``), ``--policy
MODULE:FACTORY`` names a function ``env -> policy`` (``obs -> action``, or an object with
``act``) that is marked as one with :func:`policy_factory`.  A name that is not so marked
(``os:system``, say) is refused before it is called: a command line never calls an
arbitrary function.
"""

from __future__ import annotations

import difflib
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import Annotated, Any, Literal, TypeVar

import tyro

from worlds.validation import declare_fields

from .commands import UsageError, command_main, doc_summary, out_folder, parse
from .registry import TARGET

__all__ = ["RenderArgs", "world_id", "policy_factory", "resolve_policy", "main"]

F = TypeVar("F", bound=Callable[..., Any])


def policy_factory(fn: F) -> F:
    """Mark ``fn`` (``env -> policy``) as a policy factory that ``skillworks render --policy MODULE:NAME`` may call."""
    fn.__skillworks_policy_factory__ = True  # type: ignore[attr-defined]
    return fn


def resolve_policy(target: str) -> Callable[[Any], Any]:
    """The policy factory named ``MODULE:NAME``, imported but not called; a :class:`UsageError` unless it exists
    and is marked by :func:`policy_factory`."""
    if not TARGET.fullmatch(target):
        raise UsageError(f"--policy must be 'random' or MODULE:FACTORY, got {target!r}")
    module_name, _, name = target.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError) as e:
        raise UsageError(f"--policy {target}: {e}") from None
    if not getattr(factory, "__skillworks_policy_factory__", False):
        raise UsageError(f"--policy {target}: {name} is not a policy factory (mark a function env -> policy with "
                         "@skillworks.render.policy_factory)")
    return factory


@declare_fields()
@dataclass
class RenderArgs:
    """The ``skillworks render`` command line."""

    world: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="WORLD")]
    """World id or short name, e.g. worlds/FourRooms-v0 or FourRooms."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Folder of the video (default runs/render-<time>)."""
    seed: int = 0
    """Episode seed (also seeds the random policy)."""
    max_steps: int = 500
    """Step limit of the episode."""
    fps: float | None = None
    """Frames per second (default: the world's)."""
    policy: str = "random"
    """random, or MODULE:FACTORY: a function env -> policy (obs -> action, or an object with act)."""
    format: Literal["gif", "mp4"] = "gif"
    """Video format (mp4 needs imageio-ffmpeg)."""
    quiet: bool = False
    """Do not print what was written."""

    def __post_init__(self):
        if self.max_steps < 1:
            raise ValueError(f"--max-steps must be ≥ 1, got {self.max_steps}")
        if self.fps is not None and not self.fps > 0:
            raise ValueError(f"--fps must be positive, got {self.fps}")
        if self.policy != "random" and not TARGET.fullmatch(self.policy):
            raise ValueError(f"--policy must be 'random' or MODULE:FACTORY, got {self.policy!r}")


def world_id(name: str) -> str:
    """The registered id of a world given by id or short name (``FourRooms`` → ``worlds/FourRooms-v0``)."""
    import gymnasium as gym

    import worlds  # noqa: F401  (registers the worlds)

    ids = sorted(k for k in gym.registry if k.startswith("worlds/"))
    if name in gym.registry:
        return name
    for candidate in (f"worlds/{name}", f"worlds/{name}-v0"):
        if candidate in gym.registry:
            return candidate
    close = difflib.get_close_matches(name, ids + [i.split("/")[1].rsplit("-", 1)[0] for i in ids], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise UsageError(f"unknown world {name!r}{hint}; registered: {', '.join(ids)}")


def _render(args: RenderArgs) -> int:
    import gymnasium as gym

    from worlds.render import record_episode

    world = world_id(args.world)
    factory = None if args.policy == "random" else resolve_policy(args.policy)  # refused before any call
    out = out_folder(args.out, "render")
    env = gym.make(world, render_mode="rgb_array")
    try:
        if args.policy == "random":
            env.action_space.seed(args.seed)
            policy = lambda obs: env.action_space.sample()  # noqa: E731
        else:
            policy = factory(env)
        out.mkdir(parents=True, exist_ok=True)
        info = record_episode(env, policy, out / f"episode.{args.format}", seed=args.seed, max_steps=args.max_steps,
                              fps=args.fps)
    finally:
        env.close()
    if not args.quiet:
        print(f"wrote {info['path']}: {info['length']} steps, return {info['return']:.3g}"
              + (" (terminated)" if info["terminated"] else ""))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``skillworks render WORLD [--out DIR] [--seed S] [--max-steps N] [--policy MOD:FACTORY] [--format gif|mp4]``."""
    prog = "skillworks render"
    return command_main(prog, lambda argv: _render(parse(RenderArgs, argv, prog, doc_summary(__doc__))), argv)


if __name__ == "__main__":
    sys.exit(main())
