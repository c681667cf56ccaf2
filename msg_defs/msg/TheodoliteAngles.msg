# One raw theodolite measurement in the deck frame, after the static (axis, zero) corrections.
std_msgs/Header header   # stamp: measurement epoch; frame_id: the deck frame
string target_id         # target id from the targets config; "" = not a cooperative target
float64 azimuth          # rad, from the bow line, clockwise seen from above, [0, 2*pi)
float64 elevation        # rad, above the deck plane
