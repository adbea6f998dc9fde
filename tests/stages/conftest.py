"""Make the shared test-log builder (tests/io/logs.py) importable as ``logs``."""

import sys
from pathlib import Path

_IO = str(Path(__file__).resolve().parents[1] / "io")
if _IO not in sys.path:
    sys.path.insert(0, _IO)
