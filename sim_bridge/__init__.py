"""The simulator: the plant, the sensor and drive emulators, the simulator service (serve) on
CAN/serial, the in-process desk, the studies on it and the gain tuning; `spherepilot-sim` (cli).
It never imports the ground station; the paper's definitions come from `paper`."""
