"""The MAVLink client side of the ground station: the link and signing, commands, parameters
and param files, missions, STATUSTEXT, the vehicle status and mode transitions."""
