"""MiniGrid through options: success over held-out layouts and the env frames to reach it, against flat PPO.

Per task and training seed, :func:`skillworks.tasks.minigrid.agent.train_agent` learns the navigation
skill (its frames counted) and then SMDP Q-learning over the room's options until a validation check
reaches 0.90 or its frame budget is spent; the greedy agent is then evaluated on ``--episodes`` (500)
held-out layouts (reset seeds disjoint from training and validation).  The peer, in the same run, is
SB3's PPO on the flat env (``FlatObsWrapper``, ``MlpPolicy``; rl-zoo's MiniGrid settings: 8 envs,
``n_steps`` 512, batch 64, 10 epochs, lr 2.5e-4, γ 0.99, λ 0.95, clip 0.2, no entropy bonus; without
rl-zoo's observation normalisation) trained for the same total frames as the options agent's budget
(``--full``: 10×), evaluated on the same held-out seeds.

Figures, per task key ``<task>``:

* ``minigrid_<task>_success`` — the held-out success rate, IQM over seeds with its 95 % bootstrap
  interval (``benchmarks._report.seed_summary``); goal ≥ 0.90;
* ``minigrid_<task>_frames`` — env frames, skill learning included, when the validation check first
  reached 0.90 (a seed that never did counts at its budget + 1, censored).

The peer runs on the first ``--peer-seeds`` (2) seeds and ``--peer-episodes`` (100) held-out episodes:
its failing episodes run to the env's step limit (640 on DoorKey-8x8), which would otherwise take most of
the run.  ``--quick`` runs 1 seed, smaller budgets, 20 held-out episodes (10 for the peer).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from benchmarks._report import emit, seed_summary
from skillworks.tasks.minigrid.agent import HELD_OUT_SEEDS, AgentConfig, train_agent
from skillworks.tasks.minigrid.skills import NavigationConfig
from skillworks.tasks.minigrid.world import TASKS, task

GOAL = 0.90
PEER = "flat PPO (SB3, FlatObsWrapper MlpPolicy)"


@dataclass
class Budget:
    """Frames of one task: the skill's, the high level's most, and the held-out episodes."""

    skill: int
    high: int


BUDGETS = {"doorkey_8x8": Budget(30_000, 30_000), "fourrooms": Budget(30_000, 40_000),
           "multiroom_n6": Budget(30_000, 40_000), "keycorridor_s3r3": Budget(30_000, 40_000)}


def ppo_success(key: str, frames: int, seed: int, episodes: int) -> float:
    """Flat PPO (module docstring) trained for ``frames`` frames, greedy success on the held-out seeds."""
    import gymnasium as gym
    from minigrid.wrappers import FlatObsWrapper
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env_id = task(key).env_id
    venv = make_vec_env(env_id, n_envs=8, seed=seed, wrapper_class=FlatObsWrapper)
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=64, n_epochs=10, learning_rate=2.5e-4, gamma=0.99,
                gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=frames)
    n_par = min(episodes, 25)
    wins: list[bool] = []
    for start in range(0, episodes, n_par):
        envs = [FlatObsWrapper(gym.make(env_id)) for _ in range(min(n_par, episodes - start))]
        obs = np.stack([e.reset(seed=HELD_OUT_SEEDS + start + i)[0] for i, e in enumerate(envs)])
        done = np.zeros(len(envs), bool)
        won = np.zeros(len(envs), bool)
        while not done.all():
            actions, _ = model.predict(obs, deterministic=True)
            for i, e in enumerate(envs):
                if done[i]:
                    continue
                o, r, te, tr, _ = e.step(int(actions[i]))
                obs[i] = o
                if te or tr:
                    done[i], won[i] = True, bool(te and r > 0)
        wins.extend(won.tolist())
    return float(np.mean(wins))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["doorkey_8x8", "fourrooms"], choices=sorted(TASKS))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--peer-seeds", type=int, default=2, help="seeds of the flat PPO peer (the first ones)")
    p.add_argument("--peer-episodes", type=int, default=100, help="held-out episodes of the peer")
    p.add_argument("--quick", action="store_true", help="1 seed, smaller budgets, 20 held-out episodes")
    p.add_argument("--full", action="store_true", help="the peer gets 10x the frames")
    a = p.parse_args(argv)
    seeds, episodes, scale = (1, 20, 0.5) if a.quick else (a.seeds, a.episodes, 1.0)
    peer_seeds, peer_episodes = (1, 10) if a.quick else (min(a.peer_seeds, seeds), a.peer_episodes)
    if min(seeds, episodes, peer_seeds, peer_episodes) < 1:
        raise SystemExit(f"--seeds, --episodes, --peer-seeds and --peer-episodes must be ≥ 1, got {seeds}, "
                         f"{episodes}, {peer_seeds}, {peer_episodes}")
    bar = tqdm(total=len(a.tasks) * seeds, desc="minigrid seeds")
    for key in a.tasks:
        b = BUDGETS[key]
        cfg = AgentConfig(task=key, skill=NavigationConfig(frames=int(b.skill * scale)), high_frames=int(b.high * scale),
                          check_episodes=20 if a.quick else 50)
        budget = cfg.skill.frames + cfg.high_frames
        peer_frames = budget * (10 if a.full else 1)
        ours, frames, peer = [], [], []
        for s in range(seeds):
            res = train_agent(cfg, seed=s)
            ours.append(res.agent.success_rate(episodes))
            frames.append(res.frames_to_goal)
            if s < peer_seeds:
                peer.append(ppo_success(key, peer_frames, s, peer_episodes))
            bar.update()
        succ = float(np.mean(ours))
        summary = seed_summary(ours, peer)
        emit(f"minigrid_{key}_success", round(succ, 4), "success rate (held-out)", PEER, round(float(np.mean(peer)), 4),
             round(succ / max(float(np.mean(peer)), 1e-9), 3), goal=GOAL, met=bool(summary["iqm"] >= GOAL),
             per_seed=ours, peer_per_seed=peer, episodes=episodes, peer_episodes=peer_episodes,
             budget_frames=budget, peer_frames=peer_frames,
             **summary)
        done = [f for f in frames if f is not None]
        value = float(np.median([f if f is not None else budget + 1 for f in frames]))
        emit(f"minigrid_{key}_frames", value, "env frames to 0.90 (validation), skill included", PEER,
             peer_frames if float(np.mean(peer)) >= GOAL else None, None, reached=len(done), seeds=seeds,
             per_seed=frames, budget_frames=budget, **seed_summary(frames, cap=budget + 1))
    bar.close()


if __name__ == "__main__":
    main()
