"""selos sim_bridge: a software-in-the-loop Girona 500 AUV and its autopilot.

- `sim_bridge.sim`: the simulation (vehicle dynamics, current, the autopilot's inner loops,
  heave, sensor noise, scenarios, the offline closed loop and `selos-bridge simulate`).
- `sim_bridge.mavlink`: the same vehicle as an ArduSub over MAVLink (`selos-bridge serve`):
  the pure cores (modes and commands, mission protocol, parameters, telemetry, setpoints),
  the wire codec, the UDP links, a bad-radio model and the in-process loopback.
- `sim_bridge.lab`: what runs experiments on it: sweeps (process pool, Dask), benchmarks,
  the numpy baselines, the paper's figures, the demo, and the real ArduSub SITL harness.
- `sim_bridge.cli`: the `selos-bridge` command.
"""
