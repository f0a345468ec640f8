"""The fixed-rate control loop (``control_loop``: read -> estimate -> mode -> control -> write,
with timing statistics) and its clocks (``clock``: the wall clock, the simulator's lockstep)."""
