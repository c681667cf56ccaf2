# The outcome of one calibration (pre-mission or offline), also the row the regression database keeps.
std_msgs/Header header
string calibration_id
string decision          # "accepted", "blended" (Eq. 15), "extrapolated", "failed"
float64 err_roll         # rad, ErrR
float64 err_pitch        # rad, ErrP
float64 err_heading      # rad, ErrH
float64 fusion_roll      # dR in [0, 1] (Eq. 9 fusion weight for roll)
float64 fusion_pitch     # dP in [0, 1]
float64 sea_state_ks     # Ks, Eq. 13
float64 rms_azimuth_before    # rad
float64 rms_elevation_before  # rad
float64 rms_azimuth_after     # rad
float64 rms_elevation_after   # rad
uint32 samples
string message           # human-readable reason, always set for "failed"
# Additions beyond the contract (standard errors of the estimates, rad).
float64 err_roll_stddev
float64 err_pitch_stddev
float64 err_heading_stddev
# How the errors were obtained (CONTRACT): "segmented" (the paper's Eq. 7-9), "joint"
# (joint robust fit), or one entry per parameter, e.g.
# "roll=segmented pitch=one-sided:E heading=segmented"; "" when not estimated.
string estimator
# Covariance of the estimated parameters (row-major, n x n, n = len(covariance_parameters));
# parameter names as the fields above ("err_roll", "err_pitch", "err_heading", ...),
# units theirs squared (rad^2). Empty when unknown.
string[] covariance_parameters
float64[] covariance
float64 condition_number  # of the Eq. 6 design of the data; NaN when unknown
# Clock offset in force (CONTRACT), s: attitude stamp minus measurement epoch, applied as
# attitude(t + time_offset); 0 when neither known nor estimated. Its standard error, s;
# NaN when not estimated (or not determined: too little motion).
float64 time_offset
float64 time_offset_stddev
# Attitude-error terms that follow the motion (docs/method.md, "Attitude errors that follow
# the motion"): δ_axis = err_axis + Σ_k motion_coefficients[k]·(x_k − motion_centres[k]),
# x_k the regressor of motion_terms[k] ("<axis>:<regressor>", e.g. "roll:roll_accel") of the
# measured attitude; coefficients in rad per the regressor's SI unit (rad, rad/s, rad/s²,
# rad² for roll_pitch), swings taken about motion_reference = [roll, pitch], rad. Empty
# lists: the constants only.
string[] motion_terms
float64[] motion_coefficients
float64[] motion_centres
float64[] motion_reference
