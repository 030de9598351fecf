"""sim: the quadrotor plant (6-DOF rigid body, rotors, battery, ground, wind, slung load).

Pure maths: no sockets, clocks or printing. See sim.plant for the API.
"""

from .layout import MODE_MOTOR, MODE_WRENCH
from .plant import Environment, Plant, PlantInputError, load_angles
from .vehicle import Vehicle, VehicleError, load_vehicle, shipped_vehicles

__all__ = ["Plant", "Environment", "PlantInputError", "Vehicle", "VehicleError", "load_vehicle",
           "shipped_vehicles", "load_angles", "MODE_MOTOR", "MODE_WRENCH"]
