# 34-m DSN antenna (Gawronski, Ch. 2, Table 2.1; limits Ch. 11.1.1; CPP eq 11.7; anti-windup eq 11.8)
# Usage: ros2 run antenna_pointing <node> --ros-args --params-file params/dsn34m.yaml
/velocity_loop_plant:
  ros__parameters:
    model: dsn34m
    servo_rate_hz: 50.0          # dt = 0.02 s
    internal_rate_hz: 1000.0
    rate_limit_deg_s: 0.8
    accel_limit_deg_s2: 0.4
    limits_enabled: true
    encoder_resolution_deg: 0.0
    encoder_noise_deg: 0.0
    command_timeout_s: 0.2
    initial_az_deg: 0.0
    initial_el_deg: 45.0
    az_elevation_dependent: false  # true: the AZ structure follows the elevation (Ch. 3.2.4);
    #                                then give lqg / hinf az_schedule_step_deg (30) below

/position_controller:
  ros__parameters:
    controller_type: pi
    servo_rate_hz: 50.0
    kp: 0.6                      # Fig. 7.7 low-gain PI (kp = 1.6 makes the 34-m antenna vibrate)
    ki: 0.06                     # below the critical 0.25 kp^2 = 0.09 (eq 7.10)
    kaw: 2.0                     # Fig. 11.12
    feedforward: true            # Ch. 7.5
    antiwindup: true
    cpp: true                    # Ch. 11.1.1
    cpp_ko: 0.88
    cpp_kv: 5.0
    cpp_beta: 20.0
    cpp_accel_fraction: 0.9
    rate_limit_deg_s: 0.8
    accel_limit_deg_s2: 0.4
    ki_guard: true
    stability_guard: true        # refuse PI / PID gains that vibrate the 34-m (e.g. kp 1.6)
    pid_kp: 0.6                  # controller_type pid: the PI's gains, no derivative. The
    pid_ki: 0.06                 #   Table 10.1 PID (kp 2.2, rigid antenna) is above this
    pid_kd: 0.0                  #   antenna's critical gain 1.31 and the guard refuses it
    command_timeout_s: 0.5
    encoder_timeout_s: 0.03       # 1.5 servo periods: zero rate and ERROR within 2 ticks
    az_schedule_step_deg: 0.0     # lqg / hinf: one AZ design per elevation band (30: 15, 45,
    #                               75 deg); the 45-deg H-inf is unstable above 75 deg EL on
    #                               the elevation-dependent plant

/trajectory_predict:
  ros__parameters:
    publish_rate_hz: 50.0
    profile: sine                # a moving target
    az_deg: 0.0
    el_deg: 45.0
    sine_az_amplitude_deg: 2.0
    sine_el_amplitude_deg: 1.0
    sine_period_s: 120.0
    sun_avoidance_deg: 0.0       # e.g. 10: refuse real targets, tables and slews near the Sun

/wind_disturbance:
  ros__parameters:
    mean_speed_kmh: 16.0         # the Table 8.1 wind (Madrid field test, 15-16 km/h)
    direction_deg: 0.0
    gust_model: 2                # torque at the drives (Ch. 5.2.2)
    steady_enabled: true
    gusts_enabled: true
    seed: 1
    output_rate_hz: 50.0

/rf_sensor:
  ros__parameters:
    mode: conscan                # Ch. 12.3: conical scan closing the RF beam loop
    closed_loop: true
    conscan_radius_mdeg: 1.55
    scan_period_s: 20.0          # book 60 s; shorter so the one-minute demo sees three circles
    target_offset_el_mdeg: 2.0   # the true target is off the predicts by this (to be found)
    target_offset_xel_mdeg: -1.5
    beamwidth_mdeg: 17.0
    snr_db: 40.0
