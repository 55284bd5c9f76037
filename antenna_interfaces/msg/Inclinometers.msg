# Four two-axis inclinometers at the alidade (Fig. 13.2).
std_msgs/Header header
float64 az_deg
float64[4] x_mdeg
float64[4] y_mdeg
