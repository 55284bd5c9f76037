# Commanded az/el trajectory sample, published by trajectory_predict at the servo rate.
# Rates and accelerations come from the source (analytic), for feedforward (Ch. 7.5).
std_msgs/Header header
string mode            # TRACK, SLEW, STOP, STOW (operating mode), TEST (built-in test profile)
string source          # profile or source type: step, ramp, sine, acquire_track, predicts, fixed,
                       # tle, celestial, body (Sun, Moon, planet), dsn_predicts
string target          # target name (satellite, radio source, file) or ''
float64 az_deg         # on the chosen cable-wrap branch
float64 el_deg
float64 az_rate_deg_s
float64 el_rate_deg_s
float64 az_accel_deg_s2
float64 el_accel_deg_s2
bool in_coverage       # false when a table is sampled outside its time span (clamped)
bool on_target         # great-circle distance command - encoder (and, in a keyhole plan, target - encoder) below on_target_threshold_mdeg
float64 time_to_target_s        # rest-to-rest slew time estimate to the command (0 when on target)
float64 unavoidable_error_mdeg  # peak distance planned track - true target (keyhole, rise/set)
