"""SpherePilot onboard autopilot: model, fractional operators, controllers (and, later, I/O)."""
