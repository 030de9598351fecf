"""vfc: a simulated PX4-like quadcopter autopilot."""
