"""The PushT family: ``gym_pusht/PushT-v0`` (Diffusion Policy, LeRobot) through options, learned from interaction.

:mod:`~skillworks.tasks.pusht.world` adapts the env (its own action, reward and success rule)
and gives the block's shape as data; :mod:`~skillworks.tasks.pusht.motion` holds the written
motion skills (walk around the block, press); :mod:`~skillworks.tasks.pusht.options` makes each
push an option; :mod:`~skillworks.tasks.pusht.planner` learns the option model of the pushes and
plans on it; :mod:`~skillworks.tasks.pusht.learning` trains and measures on held-out episodes.
Needs the ``pusht`` extra (gym-pusht, which pins pymunk < 7).
"""
