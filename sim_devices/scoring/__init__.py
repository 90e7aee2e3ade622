"""Ground truth of a trial (for trial reports, tests and benchmarks only, never the workflow)."""
