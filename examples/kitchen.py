"""The kitchen robot: the shipped skills as per-block options, SMDP Q-learning over them.

One file, read top to bottom: the settings are a dataclass (its fields are the flags,
``python examples/kitchen.py --help``), then the kitchen, its skills (the shipped gains of
``skills/trained``), the per-block options (approach, grasp, carry, place — or approach,
push without the gripper) on the block-status abstraction, SMDP Q-learning over them, and
a greedy evaluation on fresh kitchens.  ``skillworks kitchen`` is the full experiment
(skill training, several seeds, figures, a resumable run folder).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import tyro

from skillworks.tasks.kitchen.options import high_level_env, kitchen_world
from options.learners import QLearning
from options.smdp import evaluate
from skillworks.tasks.kitchen.skills import load_skills


@dataclass
class Args:
    mode: Literal["grip", "push"] = "grip"
    """grip: approach, grasp, carry, place; push: approach, push."""
    n_blocks: int = 3
    """Blocks (dishes) on the counter."""
    episodes: int = 60
    """High-level learning episodes."""
    eval_episodes: int = 10
    """Greedy episodes on fresh kitchens after learning."""
    max_episode_steps: int = 300
    """Primitive steps per episode."""
    gamma: float = 0.99
    """Discount γ."""
    alpha: float = 0.5
    """Step size α."""
    epsilon: float = 0.1
    """Exploration ε."""
    seed: int = 0
    """Seed of learning (evaluation kitchens are seeded apart)."""


if __name__ == "__main__":
    args = tyro.cli(Args)

    # the skills: trained gains for block 0 (each option asks for its own block with for_block)
    skills = load_skills(args.mode, kitchen_world(args.mode, args.n_blocks, args.max_episode_steps))

    # the SMDP: one option per (block, skill), observed through which blocks are done and where the agent is
    env, status = high_level_env(args.mode, skills, args.n_blocks, args.max_episode_steps, args.gamma)
    print(f"{len(env.options)} options over {status.n_states} abstract states: "
          f"{', '.join(o.name for o in env.options[:4])}, ...")

    # SMDP Q-learning over the options (initiation sets mask the choices)
    learner = QLearning(status.n_states, len(env.options), alpha=args.alpha, epsilon=args.epsilon, seed=args.seed)
    history = learner.learn(env, total_episodes=args.episodes).episode_stats
    tail = history[-max(1, args.episodes // 5):]
    print(f"learning: cleared {np.mean([h['success'] for h in tail]):.2f} of the last {len(tail)} episodes, "
          f"{np.mean([h['steps'] for h in tail]):.0f} primitive steps each")

    # greedy evaluation on fresh kitchens
    evals = evaluate(learner, env, args.eval_episodes, deterministic=True, seed=10 ** 6)
    print(f"greedy: cleared {np.mean([e['success'] for e in evals]):.2f} of {args.eval_episodes} fresh kitchens, "
          f"{np.mean([e['steps'] for e in evals]):.0f} primitive steps each")
