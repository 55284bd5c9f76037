# Nonlinear two-motor drive state of the velocity_loop_plant (book Ch. 11.2-11.3), published at
# the servo rate on /drive_state while an axis runs the nonlinear drive simulation
# (friction / backlash / torque bias / dither enabled). Index 0 = motor 1, 1 = motor 2.
std_msgs/Header header
bool az_active                  # azimuth on the nonlinear simulation (else its fields are 0)
float64[2] az_motor_current_a   # armature currents
float64[2] az_motor_torque_nm   # km * current
float64[2] az_gear_torque_nm    # gearbox output torques (eq 11.21 with the backlash gap)
bool[2] az_in_gap               # gear inside its backlash gap
float64 az_friction_torque_nm   # dry friction about the axis (eq 11.9-11.14)
string az_friction_regime       # off | moving | stuck | breakaway
bool el_active
float64[2] el_motor_current_a
float64[2] el_motor_torque_nm
float64[2] el_gear_torque_nm
bool[2] el_in_gap
float64 el_friction_torque_nm
string el_friction_regime
