# LMT-like 50-m telescope, LL configuration (Gawronski Ch. 8.5.6, Fig. 8.21): the LQG velocity
# loop of Ch. 8.5.5 inside the plant (velocity_controller: lqg; core.lmt.lqg_velocity_loop_c)
# and the LQG position loop designed on it (design_model: lmt50m_lqg), both at 1 ms.
# Position LQG weights (one set for both axes): q_p 1e5, q_f1 1 as the fig8_25 scenario's EL
# (core.lmt.POSITION_LQG_WEIGHTS), with q_i 1e6 instead of its wind-only 10: a tracking antenna
# needs the integral. With q_i 10 the error in a velocity offset (a 0.1 deg/s sine start) is
# 2-7 mdeg and decays over a minute; with 1e6 it is gone in 2 s, for 6 % more wind error
# (EL 0.086 mdeg rms against 0.081 in 12 m/s gusts).
# CPP kv 6, ko 0.93, beta 30 (Ch. 8.5.5) at half the acceleration limit; limits 1 deg/s, 0.5 deg/s^2 (Ch. 8.5.3).
# LP instead of LL: `ros2 param set /position_controller controller_type pid` (PID kp 10, ki 6,
# kd 5 with a 0.2-s derivative filter, Ch. 8.5.5). PP / PL: params/lmt50m.yaml.
# Usage: ros2 run antenna_pointing <node> --ros-args --params-file params/lmt50m_ll.yaml
/velocity_loop_plant:
  ros__parameters:
    model: lmt50m
    velocity_controller: lqg
    servo_rate_hz: 1000.0
    internal_rate_hz: 1000.0
    rate_limit_deg_s: 1.0
    accel_limit_deg_s2: 0.5
    limits_enabled: true
    encoder_resolution_deg: 0.0
    encoder_noise_deg: 0.0
    command_timeout_s: 0.2
    initial_az_deg: 0.0
    initial_el_deg: 45.0

/position_controller:
  ros__parameters:
    controller_type: lqg
    design_model: lmt50m_lqg
    servo_rate_hz: 1000.0
    lqg_q_i: 1000000.0
    lqg_q_p: 100000.0
    lqg_q_f: [1.0]
    lqg_r: 1.0
    lqg_w: 1.0
    kp: 3.0                      # PI, if switched to controller_type pi (Ch. 8.5.3)
    ki: 1.0
    kaw: 2.0
    feedforward: true
    antiwindup: true
    cpp: true
    cpp_ko: 0.93                 # Ch. 8.5.5
    cpp_kv: 6.0
    cpp_beta: 30.0
    cpp_accel_fraction: 0.5      # core.lmt.CPP_LL: the LL loop needs the margin
    #                              (with ko 0.93 above the no-overshoot bound ~2 a/v_max = 0.5:
    #                              position_controller WARNs, large steps overshoot; README)
    rate_limit_deg_s: 1.0
    accel_limit_deg_s2: 0.5
    ki_guard: true
    pid_kp: 10.0                 # LP position PID, Ch. 8.5.5 (controller_type: pid)
    pid_ki: 6.0
    pid_kd: 5.0
    pid_tau_s: 0.2
    command_timeout_s: 0.5
    encoder_timeout_s: 0.03

/trajectory_predict:
  ros__parameters:
    publish_rate_hz: 50.0
    profile: sine
    az_deg: 0.0
    el_deg: 45.0
    sine_az_amplitude_deg: 2.0
    sine_el_amplitude_deg: 1.0
    sine_period_s: 120.0

/rf_sensor:
  ros__parameters:
    servo_rate_hz: 1000.0        # the plant's (its time is its /encoder ticks x 1 / this rate)
