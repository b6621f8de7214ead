# A 1.5 m/s current, stronger than the Girona 500 (about 1.43 m/s through the water at
# full surge), against the second leg: the first leg runs with it, the second straight
# into it (cannot be made good), the third with it again. The companion and the offline
# loop detect the second leg within a few seconds, say so once and follow the
# `currents.policy` (docs/MODEL.md §9): `hold` (default) keeps the best heading on the
# line and keeps trying; `skip` goes on to the third leg, which completes the mission.
name: current_against_leg
vehicle: girona500
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0.0, east_m: 0.0, yaw_deg: 0.0}
current: {speed_m_s: 1.5, direction_deg: 0.0}
waypoints_ned_m: [[30, 0], [10, 0], [40, 2]]
guidance: {law: selos_continuous, speed_m_s: 1.0, r_min_m: 0.8, a: 1.001, c: 0.001,
           acceptance_radius_m: 0.8, sideslip: true, first_leg_from: vehicle}
limits: {tau_x_n: 350, tau_n_nm: 350}
currents: {policy: hold}
duration_s: 70
