"""SpherePilot onboard autopilot: the paper's model (``model``), fractional operators, controllers
and estimator (the pure core), the modes, failsafes and vehicle around them, and the I/O: device
drivers and wire codecs, MAVLink, the onboard log; ``service`` is the composition root."""
