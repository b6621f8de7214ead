# SELOS with a realistic yaw authority (docs/MODEL.md §8): the default law, the
# paper's crab feedback (33) with the paper's R_min and R_k (what the default was), LLOS and
# ILOS, on three missions, 8 current directions, 350 / 100 / 70 N m, without and with the
# bridge's INS/DVL sensor noise (seed 1).
name: realistic_actuators
scenarios: [../paper.yaml, ../lawnmower.yaml, ../zigzag.yaml]
variants:
  - {law: selos_continuous}
  - {law: selos_continuous, label: selos_paper33, guidance: {crab_source: measured, yaw_time_s: null}}
  - {law: llos}
  - {law: ilos}
current_directions_deg: [0, 45, 90, 135, 180, 225, 270, 315]
parameters:
  limits.tau_n_nm: [350, 100, 70]
  sim.noise_seed: [null, 1]
