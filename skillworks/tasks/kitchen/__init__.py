"""The kitchen family: dishes pushed, or grasped, carried and placed, by the disk of :mod:`worlds.kitchen`.

:mod:`~skillworks.tasks.kitchen.skills` holds the per-dish controllers;
:mod:`~skillworks.tasks.kitchen.options` the kitchen seen by options (predicates, the per-block
options, the block-status abstraction); :mod:`~skillworks.tasks.kitchen.order` the order tasks
of :mod:`worlds.kitchen_tasks` (stacking, blocking, nesting) seen by options, with the planner
that knows the rules; :mod:`~skillworks.tasks.kitchen.rank_posterior` a high level told the
rule family; :mod:`~skillworks.tasks.kitchen.experiment` is ``skillworks kitchen``.
"""
