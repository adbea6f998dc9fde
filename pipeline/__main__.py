"""``python -m pipeline``: the same command group as the ``llpipe`` console script."""

from pipeline.cli import main

if __name__ == "__main__":
    main()
