# The robot's state at one control tick, as the agent publishes it (docs/messages.md).
uint32 schema               # stairpilot wire schema version (1)
string robot_id
uint64 seq
float64 stamp_s             # robot time (s)
string phase                # a Phase value, e.g. "normal_climbing_up"
string direction            # "ascend", "descend", or "" for none
bool armed
bool manual
float64 pitch_rad
float64 roll_rad
bool heading_error_valid    # false where the heading is not observable (off the slope)
float64 heading_error_rad   # 0 when heading_error_valid is false
float64 flipper_front_rad
float64 flipper_rear_rad
float64 flipper_front_ref_rad
float64 flipper_rear_ref_rad
float64 track_left_mps
float64 track_right_mps
float64 distance_m
uint64 steps_passed
string supervisor           # "ok" or "hold"
string hold_reason          # a HoldReason value, "none" when not holding
string controller           # operator id holding control, "" for none
float64 link_age_s          # age of the newest sensor frame at this tick (s)
