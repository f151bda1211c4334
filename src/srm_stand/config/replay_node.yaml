# Parameters of srm_stand.replay_node (python -m srm_stand.replay_node --ros-args
# --params-file src/srm_stand/config/replay_node.yaml -p bag:=bags/sprm01_288K_nominal).
# Every value here is the default; see docs/replay.md.
replay_node:
  ros__parameters:
    bag: ''                  # rosbag2 directory (MCAP or SQLite3)
    rate: 1.0                # 1.0 live pace, 2.0 twice as fast, 0.0 as fast as subscribers accept
    start_offset: 0.0        # s after the bag's first message
    duration: 0.0            # s of record time to play; 0 = to the end
    loop: false
    start_paused: false
    pressure_unit: Pa        # numeric (std_msgs) pressure topic played as SampleBlocks: Pa, kPa, MPa, bar, psi
    pressure_plausibility: true  # refuse such a topic whose peak is outside 1 kPa..60 MPa in that unit
    # topics: ['/stand/pressure/block']      # bag topics to play (unset = all)
    # exclude_topics: ['/rosout']
    # remap: ['/old/topic:=/new/topic']      # bag topic renames (also: --ros-args -r from:=to)
    pressure_rate: 1000.0    # Hz of /stand/pressure (block means); 0 = off
    thrust_rate: 1000.0      # Hz of /stand/thrust (block means); 0 = off
    pressure_sensor: ''      # sensor_id for /stand/pressure ('' = first pressure sensor)
    thrust_sensor: ''        # sensor_id for /stand/thrust ('' = first force sensor)
    clock_rate: 100.0        # Hz (wall) of /clock; 0 = off
    status_rate: 2.0         # Hz of /stand/replay/status (also published on every change)
    log_period: 2.0          # s between progress log lines; 0 = off
    qos_depth: 100           # depth of the replayed topics (reliable, keep last)
    wait_for_subscribers: 0  # before playing, wait for this many subscribers on each waited topic
    # wait_topics: ['/stand/pressure/block'] # unset = the block topics (or all topics of other bags)
    wait_timeout: 30.0       # s; then play anyway with a warning; 0 = wait forever
    afap_window: 32          # rate 0: messages per topic between acknowledgement waits
    spin_margin: 0.001       # s: sleep until this long before a deadline, then spin-wait
    exit_on_finish: true     # exit (code 0) when the played window ends (never with loop)
    stats_file: ''           # JSON with counters and publish lateness, written at exit
