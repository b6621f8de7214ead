# Girona 500 AUV, 3-DOF horizontal model (MODEL.md §2, §5).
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
