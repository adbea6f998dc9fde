"""Simulators: 1-DOF sway dynamics, controllers, the example-campaign writer, the control study.

They run the physics of :mod:`pipeline.physics` forwards; the pipeline inverts the same
functions, so there is one model of the hull in the code.
"""
