# One IMU sample merged with the newest joint states (docs/hardware-contract.md).
# Body frame B: x forward, y left, z up; SI units.
uint32 schema                    # stairpilot wire schema version (1)
uint64 seq                       # the driver's frame counter, from 0
float64 stamp_s                  # when the IMU sampled, robot monotonic clock (s)
geometry_msgs/Vector3 accel_mps2 # specific force in B (m/s^2): (0, 0, +9.81) level at rest
geometry_msgs/Vector3 gyro_radps # angular rate in B (rad/s), right-handed
float64 track_left_m             # accumulated belt travel since the driver started (m), + = forward
float64 track_right_m
float64 flipper_front_rad        # measured joint angle (rad): 0 = straight out, + = rotated up
float64 flipper_rear_rad
