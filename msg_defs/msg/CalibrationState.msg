# State of the pre-mission calibration state machine, published by the calibration node.
std_msgs/Header header
string calibration_id    # id of the calibration under way, "" when idle
string state             # "idle", "warm_up", "observe", "regress", "check", "wait", "accepted", "blended", "extrapolated", "failed", "aborted"
float32 progress         # 0..1 within the whole calibration
uint32 attempt           # 1-based attempt number, 0 when idle
uint32 max_attempts
uint32 samples           # target observations collected in the current attempt
string message           # human-readable detail
