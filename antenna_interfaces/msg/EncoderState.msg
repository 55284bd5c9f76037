# Velocity-loop plant output at the servo rate (velocity_loop_plant).
std_msgs/Header header
uint64 tick                 # servo tick k of the plant (the first sample is 0; lock-step stamp epoch + k dt)
float64 az_deg              # encoder (quantized, with encoder noise)
float64 el_deg
float64 az_rate_deg_s       # tachometer-like rate at the encoder
float64 el_rate_deg_s
float64 beam_az_deg         # true RF beam direction (encoder + structural beam deformation)
float64 beam_el_deg
bool braking                # velocity command timed out: drives brake to zero rate
bool az_rate_limited        # drive limiters active during the last tick (Fig. 3.7)
bool el_rate_limited
bool az_accel_limited
bool el_accel_limited
int8 az_final_limit         # at/past a final limit switch: +1 upper, -1 lower, 0 none (commands
int8 el_final_limit         #   further into it are braked; commands out of it pass)
bool single_loop             # no velocity loop (velocity_loop false, Ch. 10): the drive input is a
                             #   torque command; position_controller commands only a plant of its kind
string model                 # the plant's model as position_controller design_model names it:
                             #   dsn34m, lmt50m, lmt50m_lqg (LQG velocity loop), rigid
float64 servo_rate_hz        # the plant's servo rate (the encoder's rate)
float64 rate_limit_deg_s     # the plant's drive limiters (Fig. 3.7)
float64 accel_limit_deg_s2
