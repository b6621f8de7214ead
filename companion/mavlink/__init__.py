"""The companion's MAVLink side: the link to the autopilot and what crosses it.

| module | what |
|---|---|
| `messages` | identities, wire numbers, and the records the companion decodes from what it reads |
| `encode` | the messages it sends (heartbeat, setpoint, STATUSTEXT, parameters, mission protocol) |
| `commands` | COMMAND_LONG requests and the tracker that resends each until its ack |
| `link` | the connection (pymavlink), its URL check, and the telemetry and peer watchdogs |
| `mission_client` | the mission protocol's client side (upload, download, MAVLINK.md "Missions") |
| `signing` | MAVLink 2 signatures checked on receive (shared with the bridge) |
| `enums` | MAVLink and ArduSub enumerations both processes use (pure) |

Importing any of them selects MAVLink 2 before pymavlink is loaded (MAVLINK.md).
"""

import os

os.environ["MAVLINK20"] = "1"
