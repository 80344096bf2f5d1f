"""Flat-output trajectories for quadrotors (numpy only; imports nothing else of flatsmc).

A quadrotor is differentially flat in position and yaw: every state and input follows from
those four signals and their derivatives up to snap. This package plans such signals
(Bezier curves, minimum-snap piecewise polynomials) and samples them with analytic derivatives.
All vectors are NED world frame, SI units.
"""

from trajectories.bezier import Bezier, BezierTrajectory
from trajectories.feasibility import (
    FeasibilityLimits,
    FeasibilityReport,
    LimitCheck,
    check_feasibility,
    flatness_profile,
)
from trajectories.flat_output import FlatOutput, FlatOutputBatch, Trajectory
from trajectories.min_snap import COST_ORDERS, DerivativeConstraint, min_snap
from trajectories.polynomial import PiecewisePolynomial
from trajectories.time_allocation import allocate_durations, rescale_until_feasible
from trajectories.transform import FixedYaw, Shifted

__all__ = [
    "COST_ORDERS",
    "Bezier",
    "BezierTrajectory",
    "DerivativeConstraint",
    "FeasibilityLimits",
    "FeasibilityReport",
    "FixedYaw",
    "FlatOutput",
    "FlatOutputBatch",
    "LimitCheck",
    "PiecewisePolynomial",
    "Shifted",
    "Trajectory",
    "allocate_durations",
    "check_feasibility",
    "flatness_profile",
    "min_snap",
    "rescale_until_feasible",
]
