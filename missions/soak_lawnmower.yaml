# The soak's mission (sim_bridge/lab/bench_soak.py): a lawnmower of 72 lanes 45 m long and
# 5 m apart (soak_lawnmower.waypoints, 144 waypoints) in a 0.5 m/s current across the
# lanes, about an hour of vehicle time (3,619 s offline, RMS 0.113 m).
name: soak_lawnmower
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: -3.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 0.5, direction_deg: 90.0}
mission: soak_lawnmower.waypoints
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
sim: {step_s: 0.01, guidance_rate_hz: 20}
duration_s: 4500
