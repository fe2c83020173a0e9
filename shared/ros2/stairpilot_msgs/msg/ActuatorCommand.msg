# What the agent asks of the driver at one control tick (docs/hardware-contract.md).
uint32 schema              # stairpilot wire schema version (1)
uint64 seq                 # the agent's counter
float64 stamp_s            # the agent's tick time (s)
float64 track_left_mps     # belt surface speed (m/s), + = forward
float64 track_right_mps
float64 flipper_front_rad  # position target (rad), same convention as SensorFrame
float64 flipper_rear_rad
