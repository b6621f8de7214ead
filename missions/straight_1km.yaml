# One straight 1 km leg in the paper's current (1 m/s towards the north-east, 45 degrees to
# the leg): the paper's vehicle and guidance (missions/paper.yaml), a long run for the
# offline real-time factor of `make bench` (about 1,000 s of vehicle time).
name: straight_1km
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 1.0, direction_deg: 45.0}
waypoints_ned_m: [[0, 0], [1000, 0]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: first_waypoint}
limits: {tau_x_n: 350, tau_n_nm: 350}
sim: {step_s: 0.01, guidance_rate_hz: 20}
duration_s: 1200
