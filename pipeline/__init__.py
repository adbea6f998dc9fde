"""Open pipeline for lateral-line pressure sensing on underwater robots.

Stages turn MCAP tank logs into calibrated pressures, hydrodynamic forces, robustness analyses,
controller comparisons and a reviewable calibration report. See README.md and docs/.
"""

__version__ = "0.1.0"
