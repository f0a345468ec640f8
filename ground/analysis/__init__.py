"""The analysis of a run from its logs: the telemetry log read (telemetry_log), the paper's
indicators from telemetry (telemetry) and from the simulator's truth (truth), speed-profile
indicators (profile_metrics), and the catalog runs as the logs and web views show them."""
