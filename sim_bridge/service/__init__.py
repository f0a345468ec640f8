"""The simulator service (`spherepilot-sim serve`): the simulation loop, the bridge to the
robot's wires (CAN, serial ptys), the fault injections and the vcan hub process."""
