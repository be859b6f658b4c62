"""`elegant-mj bench`: every throughput and overhead figure, measured as ratios within one run."""
