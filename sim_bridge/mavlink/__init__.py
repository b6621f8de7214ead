"""The simulated vehicle as an ArduSub-compatible MAVLink endpoint (`selos-bridge serve`).

Pure cores: `ardusub` (modes, arming, commands, GUIDED, AUTO, failsafe: the ArduSub the
bridge behaves as), `mission` (the mission protocol), `params`, `telemetry`, `control`
(setpoints to the inner loops), `types` (the events and replies they share). The shell:
`codec` (wire frames <-> events, signing), `link` (UDP sockets), `impair` (a seeded bad
radio), `serve` (the loop, the clock, the log), `loopback` (the vehicle in-process behind a
link object, for tests) and `udp_proxy` (a lossy UDP relay)."""
