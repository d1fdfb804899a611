"""Control on a periodic orbit: periodic linearisation, periodic LQR, closed-loop simulation."""

from .closed_loop import FeedbackSimulation, simulate_periodic_feedback
from .linearize import PeriodicLinearization, linearize_periodic
from .plqr import (
    PeriodicLQRResult,
    closed_loop_multipliers,
    lifted_system,
    periodic_lqr,
    periodic_riccati_residual,
    to_statespace,
)
from .tvlqr import (
    TrackingSimulation,
    TrajectoryLinearization,
    TVLQRResult,
    linearize_trajectory,
    simulate_tracking,
    tvlqr,
)

__all__ = [
    "FeedbackSimulation",
    "PeriodicLQRResult",
    "PeriodicLinearization",
    "closed_loop_multipliers",
    "lifted_system",
    "linearize_periodic",
    "periodic_lqr",
    "periodic_riccati_residual",
    "simulate_periodic_feedback",
    "TVLQRResult",
    "TrackingSimulation",
    "TrajectoryLinearization",
    "linearize_trajectory",
    "simulate_tracking",
    "to_statespace",
    "tvlqr",
]
