"""What the vehicle tells the ground station as STATUSTEXTs: mode changes and disarms with their
cause (``transitions``), the CAN bus state (``can_bus_events``), RTK position resets and fix
loss (``rtk_events``)."""
