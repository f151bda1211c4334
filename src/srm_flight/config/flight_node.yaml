# Parameters of the flight node (python -m srm_flight.flight_node --ros-args --params-file THIS)
flight:
  ros__parameters:
    elevation_deg: 45.0          # launch elevation theta_0, deg, in (0, 90)
    rocket: r127                 # rocket data file (path) or shipped name
    reference_thrust: ''         # nominal thrust source for /flight/summary d_* fields ('' = none)
    state_rate_hz: 25.0          # /flight/state rate, Hz of flight time [1, 1000]
    path_rate_hz: 5.0            # /flight/path rate, Hz of wall time [0.1, 50]
    live_rtol: 1.0e-4            # rtol of the live flight behind /flight/state (display only) [1e-8, 1e-3]
    ignition_threshold_n: 500.0  # thrust starting a flight, N
    burnout_fraction: 0.02       # burnout when thrust < this fraction of the peak ...
    burnout_hold_s: 0.05         # ... for this long, s
    stream_timeout_s: 0.5        # or when /stand/thrust is silent this long (wall), s
    max_gap_s: 0.05              # thrust time steps longer than this are reported, s
    dispersion_samples: 200      # Monte Carlo samples after burnout (0 = none) [0, 5000]
    dispersion_seed: 0           # its random seed
    dispersion_confidence: 0.9973  # share of impacts in the safety interval of /flight/summary
    dispersion_timeout_s: 120.0  # give the dispersion up after this long (wall), s
