# Progress of the replay node (published on change of state and at about 2 Hz).

std_msgs/Header header

uint8 STATE_STOPPED = 0
uint8 STATE_PLAYING = 1
uint8 STATE_PAUSED = 2
uint8 STATE_FINISHED = 3
uint8 state

# Path of the bag being replayed.
string bag

# Record time (seconds since the bag's first message) of the last published message.
float64 position
# Start offset and end of the played window, seconds since the bag's first message.
float64 start
float64 end

# Playback rate factor (1.0 = live pace, 0.0 = as fast as subscribers accept).
float64 rate
bool looping
uint32 loop_count

uint64 blocks_published
uint64 samples_published
uint64 messages_published

# Messages published so far per topic (end-to-end accounting: a consumer that has received
# fewer once the state is FINISHED has lost messages). Same order in both arrays.
string[] topic_names
uint64[] topic_counts
