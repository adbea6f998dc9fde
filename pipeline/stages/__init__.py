"""Stages: one module per pipeline stage, each a pure worker over declared inputs."""
