# Fused ship state published by the fusion node at the attitude rate.
std_msgs/Header header              # stamp: the attitude epoch; frame_id: the station frame
ShipAttitude attitude               # measured attitude (rad), as received or converted from the Imu
float64 latitude                    # deg, WGS-84, station T (Kalman-filtered from the antennas)
float64 longitude                   # deg
float64 height                      # m, ellipsoidal
float64[9] position_covariance      # m^2, ENU, row-major, of T
float64 antenna_disagreement        # m, |T from antenna 1 - T from antenna 2|; NaN with < 2 antennas
uint8 antennas_in_use               # 0, 1 or 2
bool gps1_ok
bool gps2_ok
bool valid                          # false: attitude stale or no antenna; do not use
string status_message               # why not valid, or which antenna was lost
