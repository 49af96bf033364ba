"""Public checks: what the one-line self-check in each student notebook runs (shipped to students)."""
