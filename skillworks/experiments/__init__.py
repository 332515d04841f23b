"""Experiments: the set-ups behind the figures (each command's module has a ``main(argv)``).

``hallway`` (and ``hallway_continuous``, whose skills ``hallway_skills`` trains), ``kitchen``,
``option_learning``, ``option_critic``, ``course``, and ``ablations`` (the built-in sweep suites).
"""
