"""The desk: a controller wired to the plant in one process (`spherepilot-sim experiment`): one
experiment and its indicators (experiment), a grid of runs (grid), the rigs (rigs) and the
estimation-error log (estimation_error)."""
