# Measured RF beam pointing error (rf_sensor, Ch. 12).
std_msgs/Header header
string method               # off, monopulse, conscan, sliding, lissajous, rosette (rf_sensor's
                            #   mode; off: published at the servo rate, valid false, the errors
                            #   the last measurement, zero in a node started in off)
float64 el_error_mdeg
float64 xel_error_mdeg
float64 received_power      # normalized carrier power, eq 12.18
bool valid
