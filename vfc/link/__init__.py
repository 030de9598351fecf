"""vfc's MAVLink 2 endpoint: one module per MAVLink microservice, as MAVSDK has one plugin per microservice.

connection (UDP links, parsing, signing), heartbeat (identity, GCS link health),
telemetry (streams, SET_MESSAGE_INTERVAL / REQUEST_MESSAGE), command (COMMAND_LONG /
COMMAND_INT), params (the parameter protocol), mission (mission, fence and rally
transfers), offboard (set-points and sticks); endpoint ties them to a Flight.
The control code never imports this package: it only reads the vehicle and calls
the commander, the parameter registry and the navigator.
"""

import os

# pymavlink picks its dialect version when mavutil loads; MAVLINK20 must be set before any pymavlink import so
# that every frame, from the first, is MAVLink 2 (QGC stable falls back to v1 otherwise: qgc.md section 1).
os.environ["MAVLINK20"] = "1"
