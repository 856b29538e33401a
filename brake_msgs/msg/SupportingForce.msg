# Supporting force F_S measured in the support arm: the feedback signal of the loop.
std_msgs/Header header
# Supporting force F_S [N]; > 0 pulling (forward travel), < 0 pushing (backward travel).
float64 force
