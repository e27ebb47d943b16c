"""setpoint_schedule: a scenario's setpoint schedule (paper Table 2) as a small FMU whose outputs
feed a DP controller's setpoint inputs ``eta_ref.*``, so a system file carries the schedule by
parameters and connections alone."""
