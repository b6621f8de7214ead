# The companion beside ArduSub flying the Girona 500 with missions/ardusub/girona500.parm
# (docs/MODEL.md §13.7): what it cannot read from the autopilot, said once here.
#
#   selos-companion run --connect tcp:127.0.0.1:5762 --config missions/ardusub/girona500_companion.yaml
#
# Everything else is the default: `velocity_setpoint: auto` picks `surge` from FRAME_CONFIG 4,
# `crab_source: auto` the paper's measured crab from ARSPD_TYPE 0 (no speed through the water).
guidance:
  # (A2): ATC_RATE_Y_MAX 40 deg/s, which GUIDED's 60 deg/s slew does not exceed; R_min and
  # the circle of acceptance are at least U_d / this, 1.43 m at 1 m/s
  yaw_rate_max_rad_s: 0.6981317007977318
  # slow into right-angle corners to 0.3 m/s, turning at 40 deg/s on a 0.43 m circle
  # (measured against 0.559 m/s, which turns within R_min = 0.8 m: lawnmower in calm water
  # 0.078 against 0.153 m RMS, in 0.5 m/s across 0.240 against 0.259 m; docs/MODEL.md §13.7)
  corner_speed_m_s: 0.3
  # the measured crab's low-pass is 1 + (r / 10 deg/s)^2 times slower while turning at r
  sideslip_turn_rate_rad_s: 0.17453292519943295
