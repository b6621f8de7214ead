"""The simulation: the Girona 500's dynamics in a current, the autopilot's inner loops, and
the offline closed loop. Pure models (`vehicle`, `autopilot`, `plant`, `current`, `heave`,
`navnoise`, `closedloop`) plus the scenario loader and the `simulate` shell (`offline`)."""
