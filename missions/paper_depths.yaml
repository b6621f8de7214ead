# The paper mission (missions/paper.yaml) with depths: 2, 5, 5, 1 and 1 m (mission items at
# altitudes -2, -5, -5, -1, -1 m, frame GLOBAL_RELATIVE_ALT), from the surface. The horizontal
# path, current and guidance are the paper's; docs/MODEL.md §10 has the results.
name: paper_depths
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 4.0, east_m: 5.0, yaw_deg: 0.0}
current: {speed_m_s: 1.0, direction_deg: 45.0}
mission: paper_depths.waypoints
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 200
