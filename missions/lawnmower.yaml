# A lawnmower survey: four 30 m lanes 5 m apart, with a 0.6 m/s current across them.
name: lawnmower
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: -3.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 0.6, direction_deg: 90.0}
waypoints_ned_m: [[0, 0], [30, 0], [30, 5], [0, 5], [0, 10], [30, 10], [30, 15], [0, 15]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 300
