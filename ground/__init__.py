"""The ground station (`spherepilot-gcs`): the MAVLink client side (mavlink), the command-line
commands (commands), the experiment run (experiment), the demo's processes (demo), the analysis of
runs (analysis), the run catalog (runlog) and the browser station (web). It never imports
onboard or sim_bridge."""
