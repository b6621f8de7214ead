# A current stronger than the commanded speed: 0.5 m/s over ground asked, 0.8 m/s of
# cross current. Holding the track needs a crab of about 58 degrees and 0.94 m/s through
# the water: feasible, but the printed speed law (18) would ask for no surge at all.
name: strong_current
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 0.8, direction_deg: 90.0}
waypoints_ned_m: [[30, 0], [30, 15], [0, 15]]
guidance: {law: selos_continuous, speed_m_s: 0.5, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 400
