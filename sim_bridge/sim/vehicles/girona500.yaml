# Girona 500 AUV: the 3-DOF horizontal model (MODEL.md §2, §5) and a decoupled heave
# (docs/MODEL.md §10).
#
# ESTIMATES: no identified parameter set of the Girona 500 is public (the paper's source,
# Karras et al. 2013, gives no reachable table). These values are consistent with public
# simulator configurations and the vehicle's size (m = 140 kg, I_z = 35 kg m^2 plus added
# mass). Every value can be overridden from a scenario's `vehicle_params` section.
name: girona500
estimates: true
m11: 185.0      # kg      m - X_u' (added mass 45 kg)
m22: 290.0      # kg      m - Y_v' (150 kg)
m33: 65.0       # kg m^2  I_z - N_r' (30 kg m^2)
m23: 0.0        # kg m    symmetric vehicle, origin at the pivot point
x_u: 30.0       # N s/m   linear surge damping
x_uu: 150.0     # kg/m    quadratic surge damping (top speed ~1.43 m/s at 350 N)
y_v: 40.0       # N s/m
y_vv: 400.0     # kg/m
n_r: 20.0       # N m s
n_rr: 100.0     # N m s^2
tau_x_max_n: 350.0   # N    the paper's limit (2 x ~150 N surge thrusters in reality)
tau_n_max_nm: 350.0  # N m  the paper's limit (realistic: about 70-125 N m)
# Heave (docs/MODEL.md §10), decoupled from the horizontal motion. ESTIMATES from the vehicle's
# published geometry and thruster layout (Ribas et al. 2012, "Girona 500 AUV: from survey to
# intervention", IEEE/ASME Trans. Mechatronics 17(1): 1.5 x 1.0 x 1.0 m, 140 kg, two
# vertical thrusters in the basic configuration): its plan view (1.5 m x 1.0 m, seen from
# above) is about the size of its side view, so heave added mass and damping are taken as
# sway's; B is a trim of about 1 kgf positive, usual for an AUV that must surface when idle.
m_z: 290.0          # kg      m - Z_w' (added mass 150 kg, as sway)
z_w: 40.0           # N s/m   linear heave damping (as sway)
z_ww: 400.0         # kg/m    quadratic heave damping, 0.5 rho C_d A with A ~ 1 m^2, C_d ~ 0.8
tau_z_max_n: 150.0  # N       two vertical thrusters of ~75 N; top descent speed ~0.54 m/s
buoyancy_n: 10.0    # N       net buoyancy B - W, upward: idle ascent ~0.116 m/s
