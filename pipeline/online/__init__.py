"""The streaming estimator for a live vehicle (docs/online.md): built from a calibration JSON
and the campaign manifest, :meth:`OnlineEstimator.update` takes one sample of every ring's
counts and the attitude and returns the ring and vehicle forces with their standard errors and
validity, in O(1) time and memory per sample.
"""

from pipeline.online.estimator import RUNNING, ZEROING, Estimate, OnlineEstimator

__all__ = ["RUNNING", "ZEROING", "Estimate", "OnlineEstimator"]
