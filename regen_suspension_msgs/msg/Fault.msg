# A fault raised or cleared (published on /faults on change).
uint8 OVERCURRENT=0          # phase current above limit
uint8 OVERTEMPERATURE=1      # winding or magnet above its limit (Table 4.2)
uint8 DC_OVERVOLTAGE=2       # bus voltage above limit
uint8 DC_UNDERVOLTAGE=3      # bus voltage below limit
uint8 EXCITATION_TIMEOUT=4   # a corner did not get an excitation in time
uint8 SENSOR_FAULT=5         # Hall / current / stroke sensor implausible
uint8 OVERPRESSURE=6         # circuit pressure at the relief setting
uint8 CAVITATION=7           # a chamber reached vapour pressure
uint8 NODE_LOST=8            # a node stopped answering (lockstep deadline missed)
uint8 BATTERY_FULL=9         # battery full, corners switched to the dissipative load

uint8 SEVERITY_INFO=0
uint8 SEVERITY_WARNING=1
uint8 SEVERITY_ERROR=2

std_msgs/Header header
string source              # fully qualified name of the reporting node
CornerId corner            # affected corner, or CornerId.NONE
uint8 code                 # one of the codes above
uint8 severity
bool active                # true = raised, false = cleared
float64 value              # measured value that tripped it, in the unit of the quantity (A, degC, V, s, Pa)
float64 threshold          # limit it was compared with, same unit
string message             # human-readable description
