"""analysis: logs into polars tables, exploration-time tables and coverage curves.

Reads MCAP logs through :func:`recorder.read_log`; never simulates. The only package that
uses polars.
"""
