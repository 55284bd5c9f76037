# Additive command correction from rf_sensor (RF beam loop, Ch. 12) or tlc_lookup (Ch. 13).
std_msgs/Header header
string source               # rf_sensor, tlc_lookup
float64 az_offset_mdeg      # always 0 from rf_sensor and tlc_lookup (they correct in el, xel);
                            #   position_controller applies it from any other source
float64 el_offset_mdeg
float64 xel_offset_mdeg     # cross-elevation (az offset = xel / cos(el))
# the part of the offsets above that is the output of a loop closed around the position loop
# at the servo rate (rf_sensor: the monopulse loop's correction): position_controller does not
# feed its rate forward; the rest (a scan pattern, a scan's correction, which steps once per
# estimate, a TLC table, a pointing model) is shaped and fed forward
float64 feedback_az_mdeg    # (always 0 from rf_sensor and tlc_lookup)
float64 feedback_el_mdeg
float64 feedback_xel_mdeg
