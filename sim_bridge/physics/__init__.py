"""The Girona 500 as ArduPilot's JSON physics (`selos-bridge physics`, docs/MODEL.md §13):
ArduSub's SITL sends its servo outputs, the scenario's vehicle answers with its state.

Pure modules (`protocol`, `thrusters`, `imu`, `lockstep`) and a thin shell (`shell`: the UDP
loop and the log). The dynamics, heave, current and noise are `sim_bridge.sim`'s, as
`selos-bridge serve` runs them; this package imports no other part of the simulator.
"""
