# Rigid antenna (J = 1 N m s^2/rad) without the velocity loop: single-loop PID control (Gawronski
# Ch. 10, Fig. 10.1b). The position controller drives the torque directly; the command
# preprocessor (eq 11.1-11.7) carries the 0.8 deg/s and 0.36 deg/s^2 limits and the soft-limit
# braking, and the PID follows it. Table 10.1's single-loop gains (kp 300, ki 240, kd 130) are
# for a 1-kHz loop: at this 50-Hz servo they are refused (with this file's kaw 2 by the
# anti-windup check, dt kaw ki = 9.6 >= 2; with a small kaw by the stability guard, closed-loop
# |z| 1.13), so this file uses the LP PID of Ch. 8.5.5 (kp 10, ki 6, kd 5; |z| 0.979).
/velocity_loop_plant:
  ros__parameters:
    model: rigid
    rigid_inertia: 1.0
    velocity_loop: false
    servo_rate_hz: 50.0
    internal_rate_hz: 1000.0
    rate_limit_deg_s: 0.8        # the overspeed trip brakes above 1.25 x this
    accel_limit_deg_s2: 0.4      # the torque limit: J x 0.4 deg/s^2
    command_timeout_s: 0.2

/position_controller:
  ros__parameters:
    controller_type: pid
    single_loop: true
    design_worker_at_start: false   # a PID-only station: no LQG/H-inf design worker
    design_model: rigid          # the stability guard checks the rigid antenna without its loop
    servo_rate_hz: 50.0
    pid_kp: 10.0
    pid_ki: 6.0
    pid_kd: 5.0
    pid_tau_s: 0.01
    pid_d_on_measurement: false
    kaw: 2.0
    feedforward: false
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
    # no wind: the rigid antenna without its velocity loop takes none. Gust model 3 (Fig. 5.8)
    # is a velocity at the input of a velocity loop (eq 5.39-5.40, F = s/kd, kd that loop's
    # gain, Fig. 5.11): there is none here (the plant leaves it out, WARN). Models 1-2 and the
    # steady wind are the 34-m antenna's torques (N m, Ch. 5), which the normalized J = 1 of
    # eq 10.5 has no scale for (the plant leaves them out too, WARN)
    steady_enabled: false
    gusts_enabled: false
