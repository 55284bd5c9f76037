# Commanded az/el trajectory sample, published by trajectory_predict at the servo rate.
# Rates and accelerations come from the source (analytic), for feedforward (Ch. 7.5).
std_msgs/Header header
string mode            # STOP, HOLD, TRACK, SLEW, STOW, TEST
string source          # profile or target name: step, ramp, sine, acquire_track, predicts, fixed
float64 az_deg
float64 el_deg
float64 az_rate_deg_s
float64 el_rate_deg_s
float64 az_accel_deg_s2
float64 el_accel_deg_s2
bool in_coverage       # false when a predicts table is sampled outside its time span (clamped)
