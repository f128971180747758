# stand calibrated by aspring calibrate configs/calibrate_gazebo_tilt.yaml
# on logs: baseline, amp, high, freq_high
# parameters not listed keep the built-in stand's value
thigh_mass: 1.3192672279299056  # kg, identified, std 0.0607
foot_friction: 0.06979541645030302  # 1, identified, std 0.0127
foot_radius: 0.002  # m
ground_tilt: 0.17994403223899658  # rad, identified, std 0.0209
kp: 465.92837045447766  # N*m/rad, identified, std 32.7
sample: before
