"""From the drivers' samples to the estimator: each tick's new samples (``readout``), their
mounting signs, test-field frame and latency (``inputs``, with ``geo`` for WGS-84), and
MAV_CMD_INJECT_FAILURE's faults in the estimator's view (``failure_injection``)."""
