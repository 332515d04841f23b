"""The hallway family: the four rooms of Sutton, Precup & Singh (1999), on the grid and in pymunk physics.

:mod:`~skillworks.tasks.hallway.experiment` is ``skillworks hallway`` (the grid replication;
``--world continuous`` runs :mod:`~skillworks.tasks.hallway.continuous`, the trained skills of
:mod:`~skillworks.tasks.hallway.skills` as options); :mod:`~skillworks.tasks.hallway.skill_training`
trains those skills (imitation, then CEM); :mod:`~skillworks.tasks.hallway.seds` learns them
as stable dynamical systems.  The options themselves are :mod:`options.room_options`, which
builds them for any layout.
"""
