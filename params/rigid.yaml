# Rigid antenna (Gawronski eq 2.1-2.3): J = 1 N m s^2/rad, ko = 20 N m s (velocity-loop bandwidth
# B = ko/J = 20 rad/s). PI gains in the range of Fig. 7.5.
/velocity_loop_plant:
  ros__parameters:
    model: rigid
    rigid_inertia: 1.0
    rigid_ko: 20.0
    servo_rate_hz: 50.0
    internal_rate_hz: 1000.0
    rate_limit_deg_s: 0.8
    accel_limit_deg_s2: 0.4
    command_timeout_s: 0.2

/position_controller:
  ros__parameters:
    controller_type: pi
    design_model: rigid          # the plant's model (the stability guard checks the gains on it)
    servo_rate_hz: 50.0
    kp: 2.0
    ki: 0.8
    kaw: 2.0
    feedforward: true
    antiwindup: true
    cpp: true
    rate_limit_deg_s: 0.8
    accel_limit_deg_s2: 0.4

/trajectory_predict:
  ros__parameters:
    publish_rate_hz: 50.0
    profile: step
    az_deg: 0.0
    el_deg: 45.0
    step_az_deg: 0.02
    step_time_s: 2.0

/wind_disturbance:
  ros__parameters:
    # the rigid model (J, ko normalized, eq 2.1-2.3) takes no wind torque (the wind node's
    # torques are the 34-m antenna's, Ch. 5): the gust velocity input only (Fig. 5.8 model 3)
    steady_enabled: false
    gust_model: 3
