"""Pymunk worlds benchmark: step throughput, overhead, gym-pusht, render time.

Figures, each measured in this one run, as CPU time of the process doing the work
(so other load on a shared machine slows each side alike rather than whichever
runs while it peaks); every figure is the median of several rounds and the
rounds of the two sides alternate (ours, peer, ours, peer, …); the overhead
ratio compares the fastest round of each side (the one least disturbed by
other load; the median of the paired rounds' ratios is printed too):

* ``fourrooms_steps_per_s`` — :class:`worlds.four_rooms.FourRoomsEnv` (velocity
  drive, 10 substeps) stepped with pre-sampled random actions, ``reset()`` at the
  end of each episode.  Peer: a bare ``space.step`` loop, 10 calls per env step,
  on the same env's space (the same walls, disk, joint and speed-cap callback),
  replaying from the same seeded reset the same commands, set straight on the
  control body once per 10 calls, with ``reset()`` after the same steps, so both
  sides simulate bit for bit the same motion.  Ratio = ours / bare (≥ 0.83
  means the env adds ≤ 20 % to the physics).  The report also prints a loop of
  nothing but ``space.step`` calls on the space as ours left it (the disk holding
  its last command, usually pressed against a wall — more contact work, so it
  is slower than the replay and would flatter the ratio).
* ``kitchen4_steps_per_s`` — ``gymnasium.make("worlds/Kitchen-v0", n_blocks=4)``
  with pre-sampled actions.  Peer: ``gymnasium.make("gym_pusht/PushT-v0",
  obs_type="state")`` (10 substeps as well) with pre-sampled numpy actions, run in a
  virtualenv of its own (``benchmarks/.venv-pusht``, created with ``pip install
  gym-pusht`` on first use: it pins ``pymunk<7`` and ``pygame<2.7``) by a
  subprocess that reports its figure as JSON.  Ratio = ours / peer, fastest
  round of each side (the medians' ratio is printed too).
* ``render_ms`` — milliseconds per 256×256 ``rgb_array`` frame of the kitchen with
  four blocks (the busiest picture; the four rooms is printed too).  No peer.

Usage: ``python -m benchmarks.bench_worlds`` (no arguments).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import textwrap
import time
import venv
from pathlib import Path

import gymnasium as gym
import numpy as np

from benchmarks._report import emit

import worlds  # noqa: F401  (registers worlds/FourRooms-v0, worlds/Kitchen-v0)
from worlds.four_rooms import FourRoomsEnv

ROUNDS = 5
FOURROOMS_ROUNDS = 9
FOURROOMS_STEPS = 10_000
KITCHEN_STEPS = 10_000
PUSHT_STEPS = 1_500
RENDER_FRAMES = 1_000
PUSHT_VENV = Path(__file__).resolve().parent / ".venv-pusht"

PUSHT_SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    import gymnasium as gym
    import gym_pusht  # noqa: F401
    steps = int(sys.argv[1])
    env = gym.make("gym_pusht/PushT-v0", obs_type="state")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(0, 512, size=(steps, 2)).astype(np.float32)
    t0 = time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    print(json.dumps({"steps_per_s": steps / (time.process_time() - t0)}))
    """
)


def _median_rate(run, n: int) -> float:
    t0 = time.process_time()
    run()
    return n / (time.process_time() - t0)


# ---------------------------------------------------------------- four rooms vs bare space.step
def bench_fourrooms() -> None:
    env = FourRoomsEnv()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(FOURROOMS_STEPS, 2)).astype(np.float32)
    made = gym.make("worlds/FourRooms-v0")
    made.reset(seed=0)
    resets: list[int] = []  # the steps after which ``ours`` reset, replayed by the bare loop

    def ours(e=env, seed=None):
        if seed is not None:
            e.reset(seed=seed)
            resets.clear()
        t0 = time.process_time()
        step, reset = e.step, e.reset
        for i, a in enumerate(actions):
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()
                resets.append(i)
        return time.process_time() - t0

    commands = []
    for ax, ay in actions.tolist():  # the env's own arithmetic: onto the unit disk, times max_speed
        n2 = ax * ax + ay * ay
        k = env.max_speed / math.sqrt(n2) if n2 > 1.0 else env.max_speed
        commands.append((ax * k, ay * k))

    def replay(seed):
        """From the same reset, the same commands set on the control body, bare ``space.step`` calls, same resets.

        The physics is then bit for bit the same as in ``ours`` (tested in
        tests/test_four_rooms.py), so the two differ only by the env's own work.
        """
        env.reset(seed=seed)
        t0 = time.process_time()
        substeps, dt = env.substeps, env.dt / env.substeps
        control, step = env.agent.control, env.space.step
        pending = iter(resets + [-1])
        next_reset = next(pending)
        for i, c in enumerate(commands):
            control.velocity = c
            for _ in range(substeps):
                step(dt)
            if i == next_reset:
                env.reset()
                control, step = env.agent.control, env.space.step
                next_reset = next(pending)
        return time.process_time() - t0

    def bare():
        step, dt = env.space.step, env.dt / env.substeps
        for _ in range(FOURROOMS_STEPS * env.substeps):
            step(dt)

    rates = {"ours": [], "replay": [], "make": [], "bare": []}
    ratios = []
    for r in range(FOURROOMS_ROUNDS):
        rates["ours"].append(FOURROOMS_STEPS / ours(seed=r))
        rates["replay"].append(FOURROOMS_STEPS / replay(seed=r))
        ratios.append(rates["ours"][-1] / rates["replay"][-1])  # paired: adjacent runs see the same load
        rates["make"].append(FOURROOMS_STEPS / ours(made))
        rates["bare"].append(_median_rate(bare, FOURROOMS_STEPS))
    med = {k: statistics.median(v) for k, v in rates.items()}
    best_ratio = max(rates["ours"]) / max(rates["replay"])
    ratio = statistics.median(ratios)
    print(f"FourRooms, {env.substeps} substeps, random actions, median of {FOURROOMS_ROUNDS} × {FOURROOMS_STEPS} steps "
          "(CPU time):")
    print(f"  FourRoomsEnv            {med['ours']:>10,.0f} steps/s  ({1e6 / med['ours']:.1f} µs/step)")
    print(f"  bare space.step loop    {med['replay']:>10,.0f} steps/s  "
          f"({1e6 / med['replay']:.1f} µs per {env.substeps} calls + 1 command; same commands and resets)")
    print(f"  via gymnasium.make      {med['make']:>10,.0f} steps/s  (with its checking wrappers)")
    print(f"  space.step only         {med['bare']:>10,.0f} steps/s  (no commands: the disk holds its last one)")
    print(f"  overhead of the env     {1 / best_ratio:.3f}× the bare loop (fastest round of each side)")
    print(f"                          {1 / ratio:.3f}× (median of the {FOURROOMS_ROUNDS} paired rounds; "
          f"range {1 / max(ratios):.2f}–{1 / min(ratios):.2f}×)")
    emit("fourrooms_steps_per_s", round(med["ours"]), "steps/s", "bare space.step", round(med["replay"]),
         round(best_ratio, 3))


# ---------------------------------------------------------------- kitchen vs gym-pusht
def _pusht_python() -> Path | None:
    """The gym-pusht virtualenv's interpreter, creating the virtualenv on first use (``None`` if that fails)."""
    python = PUSHT_VENV / "bin" / "python"
    if python.exists():
        return python
    print(f"creating {PUSHT_VENV} and installing gym-pusht (first use only) ...", flush=True)
    try:
        venv.EnvBuilder(with_pip=True).create(PUSHT_VENV)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "gym-pusht"], check=True)
    except (OSError, subprocess.CalledProcessError) as err:
        print(f"  could not set up gym-pusht: {err}")
        return None
    return python


def _pusht_rate(python: Path) -> float | None:
    env = dict(os.environ, PYGAME_HIDE_SUPPORT_PROMPT="1", SDL_VIDEODRIVER="dummy")
    proc = subprocess.run([str(python), "-c", PUSHT_SCRIPT, str(PUSHT_STEPS)], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        print(f"  gym-pusht run failed:\n{proc.stderr[-2000:]}")
        return None
    return float(json.loads(proc.stdout.strip().splitlines()[-1])["steps_per_s"])


def bench_kitchen() -> None:
    env = gym.make("worlds/Kitchen-v0", n_blocks=4)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(KITCHEN_STEPS, 2)).astype(np.float32)

    def ours():
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()

    python = _pusht_python()
    ours_rates, peer_rates = [], []
    for _ in range(ROUNDS):
        ours_rates.append(_median_rate(ours, KITCHEN_STEPS))
        if python is not None:
            rate = _pusht_rate(python)
            if rate is None:
                python = None
            else:
                peer_rates.append(rate)
    mine = statistics.median(ours_rates)
    peer = statistics.median(peer_rates) if peer_rates else None
    best_ratio = max(ours_rates) / max(peer_rates) if peer_rates else None
    print(f"Kitchen, 4 blocks, 10 substeps, gymnasium.make, median of {ROUNDS} × {KITCHEN_STEPS} steps (CPU time):")
    print(f"  KitchenEnv              {mine:>10,.0f} steps/s  ({1e6 / mine:.1f} µs/step)")
    if peer is None:
        print("  gym-pusht               unavailable")
    else:
        print(f"  gym-pusht (state obs)   {peer:>10,.0f} steps/s  (median of {len(peer_rates)} × {PUSHT_STEPS} steps)")
        print(f"  ratio                   {best_ratio:.1f}× (fastest round of each side); "
              f"{mine / peer:.1f}× (medians)")
    emit("kitchen4_steps_per_s", round(mine), "steps/s", "gym-pusht", None if peer is None else round(peer),
         None if best_ratio is None else round(best_ratio, 2))


# ---------------------------------------------------------------- rendering
def _render_ms(env) -> float:
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    times = []
    for _ in range(ROUNDS):
        total = 0.0
        for _ in range(RENDER_FRAMES // ROUNDS):
            env.step(env.action_space.low + (env.action_space.high - env.action_space.low) * rng.random(2))
            t0 = time.process_time()
            env.render()
            total += time.process_time() - t0
        times.append(1e3 * total / (RENDER_FRAMES // ROUNDS))
    return statistics.median(times)


def bench_render() -> None:
    four = _render_ms(FourRoomsEnv(render_mode="rgb_array", render_size=256, max_episode_steps=10**6))
    kitchen = _render_ms(gym.make("worlds/Kitchen-v0", n_blocks=4, render_mode="rgb_array", max_episode_steps=10**6))
    print(f"rgb_array 256×256, median of {ROUNDS} rounds of {RENDER_FRAMES // ROUNDS} frames (CPU time):")
    print(f"  four rooms              {four:.3f} ms/frame")
    print(f"  kitchen, 4 blocks       {kitchen:.3f} ms/frame")
    emit("render_ms", round(kitchen, 4), "ms", None, None, None)


def main() -> None:
    print(f"benchmarks/bench_worlds.py — python {sys.version.split()[0]}, {os.cpu_count()} CPUs\n")
    bench_fourrooms()
    print()
    bench_kitchen()
    print()
    bench_render()


if __name__ == "__main__":
    main()
