# Noise profiles of the plant simulator, selected by name (`--noise NAME`). Deterministic per seed.
# Figures of `realistic` come from the hardware survey (motor step responses, omni-wheel slip
# studies); keep them unless a measurement on the robot says otherwise.
ideal:
  motor_time_constant_s: 0.0     # first-order lag of each motor toward its commanded speed
  pwm_dead_zone: 0.0             # fraction of full PWM below which a motor does not turn
  motor_gain_error: 0.0          # each motor's fixed gain drawn uniformly from 1 +- this
  wheel_radius_error: 0.0        # each wheel's fixed true radius drawn uniformly from r (1 +- this)
  slip_sigma: 0.0                # multiplicative Gaussian noise on each wheel's ground displacement per step
  encoder_quantization: false    # whole counts (true) or exact fractional counts (false)
  # z-axis gyro, read by the STM32 over I2C (sim/sensors.py)
  gyro_rate_hz: 200.0                          # sample rate; a sample is the mean rate over its period
  gyro_noise_density_rad_s_sqrt_hz: 0.0        # white rate noise (angle random walk)
  gyro_turn_on_bias_rad_s: 0.0                 # bias at power-up drawn uniformly from +- this
  gyro_bias_random_walk_rad_s_sqrt_s: 0.0      # bias random walk (rate random walk)
  # floor fiducials: a code at every grid cell centre ((col + 0.5) s, (row + 0.5) s), map frame
  fiducial_grid_m: 0.5                         # grid cell size s
  fiducial_view_radius_m: 0.03                 # the camera sees a code within this of the robot centre
  fiducial_camera_rate_hz: 30.0                # camera frames per second
  fiducial_position_sigma_m: 0.0               # Gaussian noise on the reported x and y (code frame)
  fiducial_yaw_sigma_rad: 0.0                  # Gaussian noise on the reported yaw
  fiducial_latency_s: 0.0                      # a sighting arrives this long after its frame
  fiducial_dropout: 0.0                        # probability that a sighting is missed
# The ideal drive with the nominal motor's lag (the realistic profile's 70 ms): what a wheel PID can
# control. The simulated MCU (sim/mcu.py), which runs the firmware's PID, uses it by default.
ideal_motor:
  motor_time_constant_s: 0.070
realistic:
  motor_time_constant_s: 0.070
  pwm_dead_zone: 0.10
  motor_gain_error: 0.05
  wheel_radius_error: 0.01
  slip_sigma: 0.015
  encoder_quantization: true
  gyro_rate_hz: 200.0
  gyro_noise_density_rad_s_sqrt_hz: 8.7266e-5  # 0.005 deg/s per sqrt(Hz) (MPU-6050 class)
  gyro_turn_on_bias_rad_s: 8.7266e-3           # 0.5 deg/s
  gyro_bias_random_walk_rad_s_sqrt_s: 1.0e-4
  fiducial_grid_m: 0.5
  fiducial_view_radius_m: 0.03
  fiducial_camera_rate_hz: 30.0
  fiducial_position_sigma_m: 0.001
  fiducial_yaw_sigma_rad: 3.4907e-3            # 0.2 deg
  fiducial_latency_s: 0.030
  fiducial_dropout: 0.05
