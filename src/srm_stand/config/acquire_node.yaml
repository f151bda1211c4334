# Parameters of srm_stand.acquire_node (srm acquire; python -m srm_stand.acquire_node --ros-args
# --params-file src/srm_stand/config/acquire_node.yaml). Every value here is the default; see
# docs/acquisition.md. String arrays left empty are commented out.
acquire_node:
  ros__parameters:
    source: 'tcp://127.0.0.1:7600'  # tcp://HOST:PORT, udp://HOST:PORT or a growing CSV/TSV/TDMS file
    block_duration: 0.01  # Length of the published SampleBlocks, s
    queue_bytes: 67108864  # Ingest ring buffer between the network and the publishers, bytes
    hello_timeout: 5.0  # A TCP sender must send HELLO within this, s
    idle_timeout: 10.0  # A session silent this long is closed, s
    pressure_rate: 1000.0  # Rate of the decimated /stand/pressure stream, Hz; 0 = off
    thrust_rate: 1000.0  # Rate of the decimated /stand/thrust stream, Hz; 0 = off
    pressure_sensor: ''  # sensor_id decimated onto /stand/pressure
    thrust_sensor: ''  # sensor_id decimated onto /stand/thrust
    trigger: ''  # arm and trigger, e.g. 'p_head>0.5MPa' ('' = no trigger)
    pre: 0.2  # Pre-trigger time kept in the ring buffer and written into each firing bag, s
    post: 1.0  # A firing stops this long after the trigger condition stopped holding, s
    max_duration: 600.0  # A firing is stopped after this long even if the condition still holds, s
    output: ''  # Directory of the firing bags
    test_id: ''  # Test identifier appended to the firing bag names
    report: true  # Write the HTML report of each firing bag
    sample_rate: 0.0  # Followed CSV/TSV without a time column: sample rate, Hz
    unit: ''  # Followed file: pressure unit when the header has none
    poll_period: 0.05  # Followed file: how often it is checked for new data, s
    block_depth: 0  # Keep-last depth of the block topics; 0 = 2 s of blocks of 16 channels at block_duration
    ack_window: -1  # Every this many blocks on a topic, wait until the subscribers acknowledged them; -1 = block_depth / 2
    diagnostics_rate: 1.0  # Rate of the acquisition status on /diagnostics, Hz
    # graph_wait_nodes: []  # start-up barrier (srm run sets it): nodes that must be up and matched
    graph_recorder: ''  # Start-up barrier: the recorder node, subscribed to every published topic
    # graph_wait_extra: []  # Start-up barrier: 'topic=N' each, N subscribers outside the graph as well
    graph_timeout: 30.0  # start-up barrier: fail after this, s
    wait_for_subscribers: 0  # Start the source only when the pressure block topic has this many subscribers
    wait_timeout: 30.0  # start anyway after this, s (0 = wait forever)
    exit_after_session: false  # Exit when the first session ends
    timing_file: ''  # .npz of (sensor, first_index, publish ns) per block, at exit (benchmarks)
    stats_file: ''  # Write the acquisition counters as JSON here at exit
