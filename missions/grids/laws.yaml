# Every law over every current direction in 45-degree steps, on every comparison scenario.
name: laws
scenarios: [../paper.yaml, ../lawnmower.yaml, ../offset_line.yaml, ../into_current.yaml,
            ../strong_current.yaml, ../paper_realistic_yaw.yaml]
variants:
  - {law: selos}
  - {law: selos_continuous}
  - {law: elos}
  - {law: elos_linear}
  - {law: elos_exponential}
  - {law: llos}
  - {law: llos, sideslip: false}   # = the bridge's AUTO baseline (no current compensation)
  - {law: ilos}
  - {law: alos}
current_directions_deg: [0, 45, 90, 135, 180, 225, 270, 315]
