# LMT-like 50-m telescope, PP configuration (Gawronski Ch. 8.5.3-8.5.4): PI velocity loop
# 300/300 (AZ), 300/400 (EL) at 1 ms inside the plant model (core.models.lmt50m_velocity_loop);
# position PI kp 3, ki 1 with feedforward; CPP kv 6, ko 0.6, beta 20; limits 1 deg/s, 0.5 deg/s^2.
# PL: `ros2 param set /position_controller controller_type lqg`. LP and LL (the LQG velocity
# loop in the plant): params/lmt50m_ll.yaml.
# Usage: ros2 run antenna_pointing <node> --ros-args --params-file params/lmt50m.yaml
/velocity_loop_plant:
  ros__parameters:
    model: lmt50m
    servo_rate_hz: 1000.0        # dt = 0.001 s (the LMT control system is digital at 1 ms)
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
    controller_type: pi          # lqg / hinf design on design_model (below)
    design_model: lmt50m         # the LMT velocity loop (not the 34-m default)
    servo_rate_hz: 1000.0
    kp: 3.0                      # Ch. 8.5.3
    ki: 1.0                      # Ch. 8.5.3 (below 0.25 kp^2 = 2.25, eq 7.10)
    kaw: 2.0
    feedforward: true
    antiwindup: true
    cpp: true
    cpp_ko: 0.6                  # Ch. 8.5.4
    cpp_kv: 6.0
    cpp_beta: 20.0
    cpp_accel_fraction: 0.9
    rate_limit_deg_s: 1.0
    accel_limit_deg_s2: 0.5
    ki_guard: true
    lqg_q_i: 200.0               # PL (controller_type: lqg), one set for both axes (chosen):
    lqg_q_p: 200.0               #   12 m/s gust rms 0.16 AZ / 0.70 EL mdeg (book PL 0.15 / 0.74);
    lqg_q_f: [0.0, 0.0, 0.0, 0.0, 1.0]  # the scenario's per-axis q_i 10 leaves a slow ramp
                                 #   error. q_f 1 on block 5: the 0.18-Hz AZ / 0.26-Hz EL real
                                 #   pole, after the four modes (the weight it was tuned with
                                 #   when that pole came first; audit helper-160, F4).
                                 #   controller_type hinf (not tuned here): the default
                                 #   hinf_q_f [5] weights the fundamental, as its descriptor
                                 #   says (until F4 it weighted the 0.18-Hz pole: review
                                 #   helper-175 F5, AZ bandwidth 1.562 -> 1.554 Hz)
    pid_kp: 10.0                 # LP position PID, Ch. 8.5.5: for the LQG velocity loop of
                                 #   lmt50m_ll.yaml; on this PI velocity loop it is unstable
                                 #   and the stability guard refuses controller_type pid
    pid_ki: 6.0
    pid_kd: 5.0
    pid_tau_s: 0.2               # derivative filter (chosen, core.lmt.LP_TAU_S)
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
