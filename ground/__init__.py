"""Ground-station side of vfc: mission files and tools that talk to the vehicle."""
