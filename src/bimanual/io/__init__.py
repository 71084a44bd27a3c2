"""Batch input and output: task JSON/JSONL and Parquet/Arrow, parsed and written column-wise."""
