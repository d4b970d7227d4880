# The road vehicle's /clock values handed to the bag logger of `regen-suspension up --bag` a few at
# a time, on the hidden topic <vehicle namespace>/road_vehicle/_clock_record (docs/bags.md), so that
# recording /clock costs no DDS delivery every step. The logger writes each value as one
# rosgraph_msgs/Clock message of /clock; /clock itself is still published to every other reader.
uint64 index             # running number of clock_ns[0] among the vehicle's /clock values (0: the first)
int64[] clock_ns         # each /clock value [ns of sim time]
int64[] publish_time_ns  # system time at which each was due [ns since the epoch]: its log time in the bag
