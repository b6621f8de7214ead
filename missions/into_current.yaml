# A 40 m leg straight into a 0.8 m/s current, then back with it.
name: into_current
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 0.8, direction_deg: 180.0}
waypoints_ned_m: [[40, 0], [40, 4], [0, 4]]
guidance: {law: selos_continuous, speed_m_s: 0.5, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 300
