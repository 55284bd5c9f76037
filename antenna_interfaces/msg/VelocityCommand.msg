# Velocity-loop input (Fig. 3.7, u after the controller's limiters), from position_controller.
std_msgs/Header header
builtin_interfaces/Time encoder_stamp   # stamp of the encoder sample this command answers
float64 az_rate_deg_s
float64 el_rate_deg_s
