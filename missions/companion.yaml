# selos-companion run --config missions/companion.yaml: every key is optional; the values
# below are the defaults (the paper's §6 gains, MAVLINK.md's rates and timeouts). The keys
# marked SEL_* are also MAVLink parameters of the companion (compid 191, docs/MAVLINK.md
# "Parameters"); what a ground station sets is kept in companion.params.yaml beside this
# file (or in run --params FILE), and this file stays the defaults.
guidance:
  law: selos_continuous        # SEL_LAW: selos, selos_continuous, elos, elos_linear, elos_exponential,
                               # llos, ilos, alos
  speed_m_s: 1.0               # SEL_SPEED: desired ground speed U_d (DO_CHANGE_SPEED overrides per leg)
  r_min_m: 0.8                 # SEL_RMIN: R_min of the LOS circle
  a: 1.001                     # SELOS slope beyond R_min (paper (29)-(30))
  c: 0.001                     # sigmoid width of (30), m; needs a >= 1 + c / (2 R_min)
  acceptance_radius_m: 0.8     # SEL_ACC_RAD: circle of acceptance (NAV_WAYPOINT param2 overrides)
  sideslip: true               # crab-angle feedback, paper (33)
  sideslip_tau_s: 1.0          # low-pass of the measured crab angle
  sideslip_turn_rate_rad_s: auto  # SEL_CRAB_TRN: turning at r, that low-pass is 1 + (r /
                               # this)^2 times slower: a turn's sway is not a crab (null:
                               # never; auto: a quarter of the yaw rate limit)
  first_leg_from: vehicle      # vehicle: the position at engagement is waypoint 0 (paper)
  velocity_setpoint: auto      # SEL_VEL_SP: auto: from the autopilot's frame at start
                               # (ArduSub's FRAME_CONFIG: path if it pushes sideways, else
                               # surge; docs/MAVLINK.md); surge: body-x of the velocity =
                               # (18)'s surge, for vehicles whose autopilot maps it to surge
                               # (underactuated, the SITL Girona 500); path: position +
                               # velocity on the path, for a fully actuated ArduSub
                               # (BlueROV2; docs/MODEL.md §11); course: U_d along chi_d
  path_accel_m_s2: 0.5         # path: speed profile's acceleration into / out of corners
  path_corner_speed_m_s: 0.2   # path: speed at a right-angle corner, the start and the end
  path_corner_lead_m: 0.8      # path: braking for a corner ends this far before it
  path_cross_gain_1_s: 1.5     # path: extra velocity towards the track per m off it
  crab_source: auto            # SEL_CRAB_SRC: auto: current if VFR_HUD's airspeed is a
                               # speed through the water (ArduPilot's ARSPD_TYPE 13), else
                               # measured; current: crab angle from the current estimated
                               # with that speed, docs/MODEL.md §8 (C1)-(C4); measured: the paper's
                               # (32)-(33), also used while there is no valid estimate
  water_speed_max_m_s: 1.4308  # SEL_TOP_SPD: the vehicle's top speed through the water (null: unbounded)
  yaw_time_s: 0.43095          # SEL_YAW_T: sqrt(m33 / tau_N_max) of the vehicle, s (null: no (A1));
                               # 0.43095: the paper's Girona 500 (65 kg m^2, 350 N m); with
                               # 100 N m of yaw torque: 0.806
  radius_yaw_gain: 1.856       # (A1): R_min and the circle of acceptance are at least
                               # radius_yaw_gain x U_d x yaw_time_s (0.8 m for the paper's)
  # The four yaw-sized keys: auto (the default) sizes them from ArduSub's ATC_RATE_Y_MAX and
  # ATC_ACCEL_Y_MAX and the vehicle's own turns (docs/MODEL.md §13.8); a number fixes one,
  # null switches it off. With an autopilot that has no ATC_RATE_Y_MAX, auto is null.
  yaw_rate_max_rad_s: auto     # SEL_YAW_RATE (A2): the yaw rate limit, rad/s; R_min and the
                               # circle of acceptance are at least U_d / this, the turn radius
                               # (ArduSub: ATC_RATE_Y_MAX, at most GUIDED's 60 deg/s)
  yaw_accel_max_rad_s2: auto   # SEL_YAW_ACC (A2): the yaw acceleration limit, rad/s^2; adds
                               # U_d r_max / (2 this), the run while the yaw rate ramps up
  corner_speed_m_s: auto       # SEL_CRN_SPD, surge / course: ground speed at a right-angle
                               # corner, m/s (null: U_d throughout; auto: r_max R_min / 2);
                               # slows into it at path_accel_m_s2
link:
  system_id: null              # null: the first autopilot heard
  telemetry_rate_hz: 20        # LOCAL_POSITION_NED and ATTITUDE; one setpoint per sample
  stale_after_s: 0.5           # vehicle time without a sample before setpoints stop
  autopilot_timeout_s: 3.0     # wall time without an autopilot heartbeat
  connect_timeout_s: 30        # wall time to find the autopilot at start (then exit 1)
  max_lead_s: 1.0              # SEL_LEAD: longest link delay compensated (TIMESYNC); 0: off
mission:
  timeout_s: 1.5               # mission protocol: resend after this (mavlink.io's default)
  item_timeout_s: 0.25         # ... and this while waiting for an item (download)
  deadline_s: 60               # give up on a download after this much wall time in all
  min_timeout_s: 0.1           # resend sooner than the above once the round trip is known
  origin_wait_s: 2.0           # wait for GPS_GLOBAL_ORIGIN before using HOME_POSITION
engage:
  retry_s: 1.0                 # --engage: GUIDED / arm requests at most this often
end:
  action: hold                 # hold: stop and hold the heading; release: stop sending
  mode: null                   # with release: a mode to hand over to (poshold, alt_hold, ...)
  disarm: false                # with release: disarm at the end
log:
  raw_mavlink: true            # every frame both ways on /mavlink/raw (false: a lighter log)
  max_mb: 64                   # run --log-dir: a new file at this size (MB) ...
  max_minutes: 30              # ... or after this much log time (null: by size only)
  keep: 48                     # ... and the folder's oldest logs beyond this many deleted
currents:                      # a current stronger than the vehicle (docs/MODEL.md §9)
  policy: hold                 # SEL_CUR_POL: hold: best heading, keep trying; skip: next leg; warn: say only
  min_speed_made_good_m_s: 0.1 # the leg is infeasible below this speed made good ...
  resume_speed_made_good_m_s: 0.25  # ... and feasible again above this one
  confirm_s: 2.0               # vehicle time each condition must hold
  clear_s: 5.0
  estimate:
    tau_s: 2.0                 # low-pass of the current estimate (the guidance's crab uses it)
    rls_forget_s: 60.0         # forgetting time of the estimate without a water speed
    rls_min_info: 0.1          # heading spread that estimate needs to be valid
depth:                         # the depth law (docs/MODEL.md §10.5)
  gain_per_s: 1.0              # depth error -> vertical velocity (1/s); speeds: WPNAV_SPEED_UP/DN
page:                          # the operator's page (docs/OPERATOR_PAGE.md)
  http: null                   # "[HOST:]PORT" such as "0.0.0.0:8780" serves it (--http); null: off
