"""python -m evaluate: validation report, speed benchmark (and, later, the monitor benchmark)."""
