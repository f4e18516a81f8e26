"""The simulated plant and the simulator node's pacing."""
