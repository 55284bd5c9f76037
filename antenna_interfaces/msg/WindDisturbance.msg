# Wind (Ch. 5): steady and gust parts at the plant inputs, from wind_disturbance.
std_msgs/Header header
float64 mean_speed_m_s
float64 direction_deg
int8 gust_model             # 1 dish force, 2 drive torque, 3 velocity input (Ch. 5.2)
float64 az_torque_nm        # model 2 (and steady torque)
float64 el_torque_nm
float64 az_velocity_deg_s   # model 3
float64 el_velocity_deg_s
float64 dish_force_n        # model 1: the gust force on the dish (eq 5.26) in the book's scaled
                            #   structural-model units (k_F = 0.00223, eq 5.27), not newtons;
                            #   its whole moment is dish_force_n * k_T / k_F N m (k_T = 4661)
float64 az_dish_moment_nm   # model 1: its moment that rocks the dish about AZ / EL (enters the
float64 el_dish_moment_nm   #   structure at the dish); the rest is in az/el_torque_nm
