"""Design problems on the trim: NLPs, calibration and manoeuvres.

:mod:`.nlp` is the ornithopter's periodic NLP (:class:`~.nlp.OrnithopterOCP`); :mod:`.tasks`
the ready-made problems (level-flight trim, optimal kinematics, calibration to the paper's
multipliers); :mod:`.identify` the identifying calibration to the paper's monodromy matrix
with its exact sensitivities; :mod:`.manoeuvre` transitions between trims through a
multi-cycle optimal control problem with tracking feedback; :mod:`.optimize` keeps the earlier
import path of the optimisation tools. Builds on :mod:`..model` and :mod:`..flight`.
"""

__all__: list[str] = []
