"""MiniGrid (Farama ``minigrid`` 3.x) through options.

* :mod:`~skillworks.tasks.minigrid.world` — the tasks (``fourrooms``, ``doorkey_8x8``, ``multiroom_n6``,
  ``keycorridor_s3r3``) and the wrapper that reports MiniGrid's success;
* :mod:`~skillworks.tasks.minigrid.state` — rooms, passages and objects read from ``env.unwrapped``;
* :mod:`~skillworks.tasks.minigrid.skills` — the navigation skill, learned by tabular Q-learning on a
  relative-goal, egocentric observation that names no layout;
* :mod:`~skillworks.tasks.minigrid.options` — the options (initiation sets and exact subgoal
  terminations from the env's state) and the high level's view of the state;
* :mod:`~skillworks.tasks.minigrid.agent` — skill, then SMDP Q-learning over the options through
  :class:`options.env.OptionsEnv`, with every env frame counted and held-out evaluation.

Given: the option set, their initiation sets and terminations (read from the full state), the one-step
``pickup``/``toggle`` policies.  Learned: the navigation policy behind every "go to" option, and which
option to run when.
"""
