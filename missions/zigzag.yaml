# A zigzag: five 10 m legs at courses +60 and -60 degrees, so every turn is 120 degrees,
# with a 0.6 m/s current (like the lawnmower's) across the mean track.
name: zigzag
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: -3.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 0.6, direction_deg: 90.0}
waypoints_ned_m: [[0, 0], [5, 8.66], [10, 0], [15, 8.66], [20, 0], [25, 8.66]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 200
