# The road vehicle's /clock values handed to the bag logger of `regen-suspension up --bag` a few at
# a time, on the hidden topic <vehicle namespace>/road_vehicle/_clock_record (docs/bags.md), so that
# recording /clock costs no DDS delivery every step. The logger writes each value as one
# rosgraph_msgs/Clock message of /clock; /clock itself is still published to every other reader.
uint64 index             # running number of clock_ns[0] among the vehicle's /clock values (0: the first)
int64[] clock_ns         # each /clock value [ns of sim time]
int64[] publish_time_ns  # system time at which each was due [ns since the epoch]: its log time in the bag
bool acknowledge         # the vehicle waits for the logger now (back-pressure, end of the run): acknowledge at once
# With the vehicle's lockstep_record (up --bag, also --single-process) a record also carries the lockstep
# messages the vehicle sent and received since the record before, as the same CDR bytes, and the
# vehicle's own /vehicle/state: topic t of message_topic is <corner>/excitation for t = 0..3 (fl, fr,
# rl, rr), <corner>/damper_force for t = 4..7 and /vehicle/state for t = 8. The logger writes each as a
# message of its topic. Empty without lockstep_record.
uint64[] message_index   # per topic t (9 values): how many of its messages the records before carried
uint8[] message_topic    # each carried message's topic t
int64[] message_time_ns  # system time at which the vehicle sent (excitation, state) or received (reply) it [ns since the epoch]: its log and publish time in the bag
uint32[] message_size    # each carried message's CDR size [bytes]
uint8[] message_data     # the CDR bytes of the carried messages, one after another
