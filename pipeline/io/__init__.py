"""The only code that touches MCAP, Parquet or JSON files."""
