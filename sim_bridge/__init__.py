"""selos sim_bridge: a software-in-the-loop Girona 500 AUV and its autopilot.

Pure models (`vehicle`, `autopilot`, `current`) plus the shells around them: offline
closed-loop runs, figures, and (later) an ArduSub-compatible MAVLink endpoint.
"""
