"""MCAP logs for Foxglove: writing a run's log, and reading, summarising and recovering logs."""
