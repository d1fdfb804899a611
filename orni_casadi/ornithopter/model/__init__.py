"""The vehicle: problem files, units, kinematics, aerodynamics and the equations of motion.

:mod:`.params` reads and validates problem files (:mod:`.units` their units,
:mod:`.problem_file` the bounds files and the writing of problem files); :mod:`.kinematics`
is the flapping motion (Eq. 1); :mod:`.aero` the quasi-steady section (Wang et al.),
:mod:`.delaurier` DeLaurier's modified strip theory, :mod:`.tail` the horizontal tail;
:mod:`.vehicle` assembles them into :class:`~.vehicle.Ornithopter`, whose ``system`` is the
periodic system the engine solves; :mod:`.paper` holds the numbers the paper prints.
Nothing here imports the other sub-packages.
"""

__all__: list[str] = []
