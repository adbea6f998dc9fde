"""One module per pipeline stage: a pure worker over declared inputs, called by a thin CLI."""
