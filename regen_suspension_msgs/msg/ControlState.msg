# Corner control state machine of thesis Table 5.1.
uint8 READY=1      # S1 CONTROL READY: bridge off, only passive loss damping
uint8 EXECUTING=2  # S2 CONTROL EXECUTING: FOC active, damping law applied
uint8 FAULT=3      # S3 FAULT PRESENT: bridge off until FAULT_RESET with no fault left

uint8 value        # one of the constants above
