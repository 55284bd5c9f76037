# Velocity-loop input (Fig. 3.7), from position_controller: u after the controller's limiters,
# plus its dither and white-noise test signal (added after the limiters; the plant's own rate and
# acceleration limiter acts on the sum). Single loop (EncoderState.single_loop): the rates are
# torque commands, deg/s^2 at unit inertia.
std_msgs/Header header
builtin_interfaces/Time encoder_stamp   # stamp of the encoder sample this command answers
float64 az_rate_deg_s
float64 el_rate_deg_s
