"""Task rooms: one package per task family, holding everything of that family above the world.

A room holds the family's skills, its view of the world for options (predicates,
initiation and termination sets, abstractions), the learners only it uses, and its
experiment (the ``run(config, run_dir)`` and ``main(argv)`` of :mod:`skillworks.registry`).
The world classes stay in :mod:`worlds`, one per file; the generic packages
(:mod:`options`, :mod:`skills`) hold nothing named after a family, and a room imports no
other room.

``hallway``
    the four-room hallway options of Sutton, Precup & Singh (1999): the grid replication,
    the continuous four rooms with trained skills as options, and skills learned by SEDS;
``minigrid``
    Farama MiniGrid (four rooms, door-key, multi-room, key corridor): options read from the env's
    full state, a learned relative-goal navigation skill, SMDP Q-learning over the options;
``kitchen``
    the pymunk kitchen: per-dish skills (approach, grasp, carry, place, push), options
    over them, the order tasks whose rules the high level must learn;
``pusht``
    gym-pusht's PushT (Diffusion Policy, LeRobot): pushes as options, their model learned from
    interaction and planned on (the ``pusht`` extra);
``cartpole``
    PILCO's cart-pole swing-up learned from a handful of trials: a GP model and iLQR on it.
"""
