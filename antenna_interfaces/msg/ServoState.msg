# Position-loop state, published by position_controller every servo tick.
std_msgs/Header header
string controller_type      # pi, pid, lqg, hinf
string mode                 # TRACK, HOLD (no command stream), STOW, IDENT_POSITIONING, IDENT, IDENT_DONE
                            # (NO_ENCODER and LOOP_MISMATCH publish no servo state: /diagnostics)
ServoAxis az
ServoAxis el
string[] gain_names         # active gains, e.g. kp, ki, kaw, cpp_ko, cpp_kv, cpp_beta
float64[] gain_values
uint64 ticks
uint64 dropped_messages     # invalid inputs dropped since start
