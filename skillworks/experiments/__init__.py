"""Experiments that belong to no task family (each command's module has a ``main(argv)``).

``option_learning`` and ``option_critic`` (option learners on the four rooms and their
layouts), ``course`` (the course reproductions, with ``pendulum_natural``), and ``ablations``
(the built-in sweep suites).  A family's experiment lives in its room (:mod:`skillworks.tasks`);
every experiment is registered once, in :mod:`skillworks.registry`.
"""
