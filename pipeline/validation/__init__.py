"""Validation harnesses: the pipeline run on simulated campaigns and compared with their truth
(docs/validation.md). Unlike the stages, these read the campaigns' truth/ by design."""
