"""The vehicle in flight: its trim and what is read off it.

:mod:`.trim` finds the trim limit cycle (:func:`~.trim.trim`, :func:`~.trim.trim_at`), its
cycle means and the free flight from a perturbed trim; :mod:`.envelope` the validity envelope
(strip and tail angles of attack); :mod:`.airframe` the frozen-flapping airplane (static margin,
its eigenvalues); :mod:`.sting` the body fixed in a stream; :mod:`.feedback` the periodic LQR
design on the trim; :mod:`.report` the analysis report. :mod:`.figures` and
:mod:`.sting_figure` draw them (they load matplotlib, so nothing imports them at start-up).
Builds on :mod:`..model` only.
"""

__all__: list[str] = []
