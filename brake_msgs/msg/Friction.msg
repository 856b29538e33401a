# Friction coefficient between pads and disc, from the disturbance generator.
std_msgs/Header header
# Friction coefficient mu [1], in [0, 1].
float64 friction_coefficient
