"""The experiment run over MAVLink: the procedure (arm, mission, wait, stop, log), its plan
from a paper experiment or a speed-profile file (profile)."""
