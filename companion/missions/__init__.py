"""Missions: the wire-neutral mission, its files, and the waypoints the guidance follows.

| module | what |
|---|---|
| `model` | MISSION_ITEM_INT as a typed record, `Mission`, MAV_FRAME / MAV_CMD numbers |
| `files` | QGC WPL 110 and QGroundControl `.plan` files, read and written |
| `waypoints` | a mission <-> local NED waypoints and their depths |
| `geodesy` | ArduPilot's flat earth about an origin, and its inverse |

Pure plumbing shared with the simulator: no sockets, no pymavlink.
"""
