"""The generator of docs/results.md and docs/figures/ (`make results`, `python -m
results_generator`): repository tooling beside bench/, not shipped in the wheel."""
