# Pure path following: join a straight line from 20 m to its side, in still water.
# Convergence time is the point (the paper claims SELOS wins it).
name: offset_line
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0.0, east_m: 20.0, yaw_deg: 0.0}
current: {speed_m_s: 0.0, direction_deg: 0.0}
waypoints_ned_m: [[0, 0], [80, 0]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: first_waypoint}
limits: {tau_x_n: 350, tau_n_nm: 350}
duration_s: 150
