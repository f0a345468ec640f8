"""Small shared pieces of the onboard programs: the one-line error tree (``errors``), crash-safe
file writes (``fileio``) and a quiet end on a closed pipe (``closed_pipe``)."""
