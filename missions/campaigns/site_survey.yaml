# The site survey (docs/CAMPAIGNS.md): how the Girona 500 on the real ArduSub does in a
# site's currents before a dive. Eight directions the current comes from, two speeds, the
# lawnmower and the paper mission, AUTO beside the companion's defaults, launched drifting
# at the surface: 8 x 2 x 2 x 2 = 64 runs at ten times real time.
name: site_survey
frames: [json]
missions: [lawnmower, paper]
current_speeds_m_s: [0.5, 1.0]
current_from_deg: [0, 45, 90, 135, 180, 225, 270, 315]
starts: [drift]
flyers: [auto, default]
speedup: 10
# vehicle seconds from the upload: the lawnmower's 190 m take the companion about 200 s in
# 1.0 m/s across; twice that ends a run that cannot make its legs good (AUTO in 1.0 m/s)
budget_s: 400
