# Full plant truth of one brake unit (simulation only; a rig driver publishes the
# measured subset on `pressure` and `supporting_force`). SI units throughout.
std_msgs/Header header
# Brake cylinder pressure p [Pa].
float64 pressure
# Pad normal force F_N [N] (contact force of one pad on the disc).
float64 normal_force
# Friction force F_R = 2 mu F_N [N] (both pads), signed with the direction of rotation.
float64 friction_force
# Supporting force F_S = alpha F_R [N] in the support arm; > 0 pulling, < 0 pushing.
float64 supporting_force
# Brake torque M_Br = F_R r_f [N m], signed with the direction of rotation.
float64 brake_torque
# Friction coefficient mu between pads and disc [1].
float64 friction_coefficient
# Force ratio alpha = F_S / F_R of the linkage [1].
float64 alpha
# Main-valve spool position y [m]; > 0 opens the supply edge.
float64 spool_position
# Brake piston position x [m] from the released stop; contact at the running clearance.
float64 piston_position
# Brake piston velocity dx/dt [m/s].
float64 piston_velocity
# Disc angular velocity omega [rad/s]; > 0 forward travel.
float64 angular_velocity
# Lumped disc temperature [K].
float64 disc_temperature
# Suspension travel dy of the disc axle relative to the pads' centre [m].
float64 suspension_travel
# Length change dx of the support arm [m].
float64 arm_length_change
