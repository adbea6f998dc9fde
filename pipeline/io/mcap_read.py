"""Reading MCAP logs: the scanner and the decoders under one name.

:mod:`pipeline.io.mcap_scan` walks a log's records (validation, recovery of damaged logs);
:mod:`pipeline.io.mcap_decode` turns one channel's payloads into columns (JSON and ROS 2 CDR).
This module only re-exports both, so ``from pipeline.io.mcap_read import ...`` keeps working.
"""

from __future__ import annotations

from pipeline.io.mcap_decode import (
    Columns,
    DecodeError,
    decode_json,
    decode_ros2,
    ros2_decoder,
)
from pipeline.io.mcap_scan import (
    MAGIC,
    MAX_RECORD_BYTES,
    Batch,
    Channel,
    Damage,
    McapScan,
    Schema,
    read_summary_count,
)

__all__ = [
    "MAGIC",
    "MAX_RECORD_BYTES",
    "Batch",
    "Channel",
    "Columns",
    "Damage",
    "DecodeError",
    "McapScan",
    "Schema",
    "decode_json",
    "decode_ros2",
    "read_summary_count",
    "ros2_decoder",
]
