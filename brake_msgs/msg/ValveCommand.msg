# Main-valve command from the controller to the plant or rig: the spool position the
# hydromechanical force balance (or the open-loop baseline) arrived at.
std_msgs/Header header
uint8 MODE_HYDROMECHANICAL = 0
uint8 MODE_OPEN_LOOP = 1
uint8 MODE_SAFE_FALLBACK = 2
# Spool position y [m]; > 0 opens supply -> brake chamber, < 0 opens brake chamber -> tank.
float64 spool_position
# Set force F_S,set = p_set A_valve acting on the spool [N].
float64 set_force
# Which law produced this command (MODE_* above).
uint8 mode
