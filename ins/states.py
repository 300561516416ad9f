"""Named indices of the 15-state error-state vector (KF-GINS and robot_localization name them too).

Order: δr (NED position error, m), δv (NED velocity error, m/s), φ (attitude error, rad, the
small rotation from the computed to the true navigation frame), b_a (accelerometer bias, m/s²,
body), b_g (gyro bias, rad/s, body).
"""
N_STATES = 15
POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
NAMES = (
    "dr_n_m", "dr_e_m", "dr_d_m",
    "dv_n_mps", "dv_e_mps", "dv_d_mps",
    "phi_n_rad", "phi_e_rad", "phi_d_rad",
    "ba_x_mps2", "ba_y_mps2", "ba_z_mps2",
    "bg_x_rps", "bg_y_rps", "bg_z_rps",
)
