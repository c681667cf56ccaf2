# Ship attitude in the ship's own convention (METHOD.md section 1).
std_msgs/Header header
float64 roll             # rad, starboard down positive
float64 pitch            # rad, bow up positive
float64 heading          # rad, clockwise from true north, [0, 2*pi)
