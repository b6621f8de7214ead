# Tuning R_min of the paper's law (crab angle measured, (32)-(33), no (A1)) for a realistic
# yaw authority (100 N m): the paper's §4.1 says the smallest usable R_min depends on the
# actuators. Every current direction in 45-degree steps. (The default law takes R_min from
# the yaw time instead: docs/MODEL.md §8.)
name: rmin_realistic_yaw
scenarios: [../paper_realistic_yaw.yaml]
variants: [{law: selos_continuous, guidance: {crab_source: measured, yaw_time_s: null}}]
current_directions_deg: [0, 45, 90, 135, 180, 225, 270, 315]
parameters:
  guidance.r_min_m: [0.8, 1.5, 2.5, 3.5, 5.0]
