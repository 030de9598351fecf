"""logs: MCAP flight logs (writing, reading, replay, plots)."""
