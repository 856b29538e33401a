# Geometric disturbances of the linkage, from the disturbance generator.
std_msgs/Header header
# Suspension travel dy of the disc axle relative to the pads' centre [m].
float64 suspension_travel
# Length change dx of the support arm [m].
float64 arm_length_change
