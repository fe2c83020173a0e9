# A phase change, refusal, hold, reset or note from the agent (docs/messages.md).
uint32 schema      # stairpilot wire schema version (1)
string robot_id
uint64 seq
float64 stamp_s    # robot time (s)
string kind        # an EventKind value: phase, refusal, hold, reset, control, info
string phase       # the phase when it happened
string text
string code        # a HoldReason or RefusalCode value where one applies, else ""
