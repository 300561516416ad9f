"""Named offsets into the navigation state vectors (one place for the layout of both).

Nominal state (16 elements, ``nom``): geodetic latitude and longitude (rad) and height (m),
velocity in NED (m/s), the quaternion q_nb (scalar first, body FRD → NED), accelerometer bias
(body, m/s²) and gyro bias (body, rad/s).

Error state (15 elements, ``x``; also its σ and the rows/columns of its covariance P): position
error δr in NED (m), velocity error δv in NED (m/s), attitude error φ (rad, NED), accelerometer
bias error and gyro bias error.

``X_*`` are the first index of a 3-element block (``X_POS + 2`` is δr_D); ``S_*`` the same blocks
as slices.
"""

# Nominal state.
N_LAT, N_LON, N_H = 0, 1, 2
N_VEL = slice(3, 6)
N_Q = slice(6, 10)
N_BA = slice(10, 13)
N_BG = slice(13, 16)
N_NOM = 16

# Error state: block starts.
X_POS = 0
X_VEL = 3
X_ATT = 6
X_BA = 9
X_BG = 12
N_X = 15

# Error state: blocks as slices.
S_POS = slice(0, 3)
S_VEL = slice(3, 6)
S_ATT = slice(6, 9)
S_BA = slice(9, 12)
S_BG = slice(12, 15)
