"""Trims as parameters change: branches, stability boundaries, maps and sweeps.

:mod:`.branches` continues the trim in one parameter (its cycle means, validity and feedback
along the branch); :mod:`.boundary` follows a fold, period doubling or Neimark–Sacker point in
two parameters; :mod:`.stability_map` maps trims and their stability over a plane of two
parameters on Dask, with :mod:`.sweep_task` the ornithopter as a sweep task; :mod:`.figures`
draws branches and boundaries. Builds on :mod:`..model` and :mod:`..flight`.
"""

__all__: list[str] = []
