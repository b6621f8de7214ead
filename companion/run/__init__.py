"""The companion's run loop (`runner.Runner`) and the parts it coordinates, one job each.

| module | job |
|---|---|
| `runner` | the loop: polls the link, reads the wall clock, runs the timers, steps the guidance |
| `connection` | the autopilot: discovery, heartbeats, loss, commands, the vehicle clock |
| `missionsync` | the origin, the mission download and re-download, the plan |
| `navigation` | navigation samples, staleness, the stream-rate check |
| `supervision` | the current estimate, leg feasibility, the ground station's current report |
| `linkdelay` | TIMESYNC; how far forward a sample is moved for the link's delay |
| `engage` | the follower: which leg, whether to steer, the guidance step (pure) |
| `operator` | what is said: stderr, STATUSTEXT, events, status lines |
| `runlog` | the companion's MCAP topics and what is written when; `RunStats` |
| `pagestate` | the operator's page's document, built by the loop (pure) |
| `webpage` | the operator's page's HTTP server, beside the loop (`--http`) |

Only `runner` reads a clock or touches the link, and `webpage` serves the page from its
own threads (the loop hands it bytes and never waits for it); the parts take time as an
argument and send through the loop (`tests/test_purity.py`).
"""
