# Supporting-force demand F_S,set for one brake unit, from the vehicle's brake
# control (or `ros2 topic pub`). The hydromechanical controller turns it into the
# set pressure p_set = F_S,set / A_valve on the main-valve spool.
std_msgs/Header header
# Demanded supporting force F_S,set [N]. Must be finite and >= 0; 0 releases the brake.
float64 force
