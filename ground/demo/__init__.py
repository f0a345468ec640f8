"""The demo's processes: the simulator and the onboard service started, watched and stopped
as processes on this machine (processes)."""
