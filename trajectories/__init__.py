"""Flat-output trajectories for quadrotors (numpy only; imports nothing else of flatsmc).

A quadrotor is differentially flat in position and yaw: every state and input follows from
those four signals and their derivatives up to snap. This package plans such signals
(Bezier curves, minimum-snap piecewise polynomials) and samples them with analytic derivatives.
All vectors are NED world frame, SI units.
"""

from trajectories.flat_output import FlatOutput, FlatOutputBatch, Trajectory

__all__ = ["FlatOutput", "FlatOutputBatch", "Trajectory"]
