# One output per input theodolite measurement.
uint8 COMPENSATED=0      # correction applied
uint8 UNCOMPENSATED=1    # no calibration in force: raw station angles passed through
uint8 INVALID=2          # no usable attitude at this epoch: angles are NaN
std_msgs/Header header   # stamp: copied from the measurement; frame_id: the station frame
string target_id
float64 azimuth          # rad, station frame, compensated (REA)
float64 elevation        # rad, compensated (REE)
float64 raw_azimuth      # rad, station frame with the measured attitude (CA)
float64 raw_elevation    # rad (CE)
float64 correction_azimuth    # rad, ErrA = raw_azimuth - azimuth (wrapped)
float64 correction_elevation  # rad, ErrE
string calibration_id    # "" when none
uint8 status
# One standard deviation of the compensated angles (CONTRACT), rad: the calibration's
# covariance, the theodolite's and the attitude's random errors propagated to this
# measurement; for UNCOMPENSATED outputs the attitude errors' specification
# (24", 24", 72" as uniform bounds) takes the calibration's place. NaN when INVALID.
float64 azimuth_stddev
float64 elevation_stddev
