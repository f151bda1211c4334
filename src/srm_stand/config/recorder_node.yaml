# Parameters of srm_stand.recorder_node (python -m srm_stand.recorder_node --ros-args
# --params-file src/srm_stand/config/recorder_node.yaml). `srm record` options override them.
recorder:
  ros__parameters:
    # Bag directory to create (must not exist); '' = rosbag2_YYYY_MM_DD-HH_MM_SS in the cwd.
    output: ''
    # Topics to record; or all_topics: true (then `exclude` filters, hidden /_... skipped).
    topics: ['/stand/pressure/block', '/stand/thrust/block', '/stand/thrust', '/stand/pressure',
             '/stand/firing', '/stand/replay/status', '/clock']
    all_topics: false
    exclude: ''
    include_hidden: false
    # MCAP chunk compression 'none' | 'zstd'; uncompressed chunk size, bytes.
    compression: 'none'
    chunk_size: 1048576
    # New <name>_<k>.mcap at this size (bytes) or after this much log time (s); 0 = never.
    split_size: 0
    split_duration: 0.0
    # A pending chunk older than this (s) is written: bounds what kill -9 can lose.
    flush_interval: 0.5
    # Graph scan period for topics that appear later, s.
    discovery_interval: 0.5
    # Reliable topics: keep-all history (flow control instead of overwrite); keep-last depth
    # for best-effort topics (or for all with keep_all: false).
    keep_all: true
    qos_depth: 1000
    # After a wake-up, wait this long (s, 0-0.1; 0 = at once) before taking what is queued:
    # fewer, larger rounds, and the writes yield to the live analysis during a DAQ burst.
    coalesce: 0.02
    # CPU niceness added at start (0-19): the recorder's disk writes yield the CPU to the live
    # analysis (its verdict latency); the keep-all subscriptions queue what it has not written yet.
    nice: 5
