"""Target estimation (paper §4.2, eq. 4.1): an EKF on the extended Dubins model."""

from companion.estimation.estimator import REJECTION_REASONS, TargetEstimator, TargetPrediction

__all__ = ["REJECTION_REASONS", "TargetEstimator", "TargetPrediction"]
