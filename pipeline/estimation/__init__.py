"""The estimation core: pure functions and small state objects over arrays, no file I/O.

Used by the stages (``pipeline.stages``, which read, write and orchestrate), the control study
and the streaming estimator (``pipeline.online``). Imports run one way: stages -> estimation ->
physics.
"""
