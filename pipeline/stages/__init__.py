"""One module per pipeline stage: a pure worker over declared input and output paths."""
