# One axis of the position loop (ServoState).
float64 command_deg                   # r: command from trajectory_predict (+ corrections)
float64 preprocessed_command_deg      # r_p: command preprocessor output (eq 11.1-11.7), = r when CPP off
float64 encoder_deg                   # y
float64 servo_error_mdeg              # e = r - y (Ch. 6.1)
float64 integral_deg_times_s        # e_i, integral of the servo error (eq 7.1), deg*s
float64 velocity_command_deg_s        # u as sent: limited output (Fig. 3.7) plus dither and test signal;
                                      # single loop (EncoderState.single_loop): a torque command, deg/s^2 at unit inertia
float64 velocity_command_unlimited_deg_s  # u_o, controller output before the limiters
bool rate_limited
bool accel_limited
bool cpp_limited                      # CPP velocity/acceleration limiter active
float64 cpp_gain                      # k_i = ko + kv exp(-beta |e_i|), eq 11.7
