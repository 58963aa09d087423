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
realistic:
  motor_time_constant_s: 0.070
  pwm_dead_zone: 0.10
  motor_gain_error: 0.05
  wheel_radius_error: 0.01
  slip_sigma: 0.015
  encoder_quantization: true
