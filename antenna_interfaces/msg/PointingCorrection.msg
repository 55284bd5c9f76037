# Additive command correction from rf_sensor (RF beam loop, Ch. 12) or tlc_lookup (Ch. 13).
std_msgs/Header header
string source               # rf_sensor, tlc_lookup
float64 az_offset_mdeg
float64 el_offset_mdeg
float64 xel_offset_mdeg     # cross-elevation (az offset = xel / cos(el))
