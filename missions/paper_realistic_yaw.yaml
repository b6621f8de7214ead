# The paper's mission with a realistic Girona 500 yaw authority (about 70-125 N m,
# MODEL.md §5) instead of the paper's 350 N m.
name: paper_realistic_yaw
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 4.0, east_m: 5.0, yaw_deg: 0.0}
current: {speed_m_s: 1.0, direction_deg: 45.0}
waypoints_ned_m: [[10, 5], [14, 22], [21, 22], [26, 8], [32, 17.5]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 100}
duration_s: 200
