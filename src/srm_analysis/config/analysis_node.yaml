# Parameters of srm_analysis analysis_node (python -m srm_analysis.analysis_node
#   --ros-args --params-file src/srm_analysis/config/analysis_node.yaml); srm analyze
# reads the same file with --params-file. Defaults and rationale: docs/analysis.md.
analysis_node:
  ros__parameters:
    # STFT window, s (0.2048 s = 4.88 Hz bins at any sample rate)
    window_duration: 0.2048
    # STFT hop, s; one status per hop
    hop_duration: 0.0512
    # STFT bin spacing, Hz (> 0: window = 1 / this; 0: window_duration)
    frequency_resolution: 0.0
    # STFT window, samples: > 0 overrides window_duration (0: the duration)
    window_length: 0
    # STFT hop, samples: > 0 overrides hop_duration (0: the duration)
    hop: 0
    # scipy.signal window name (periodic)
    window: 'hann'
    # per-frame detrend before windowing: 'none', 'constant' or 'linear'
    detrend: 'linear'
    # dominant-mode search band, low edge, Hz
    band_low: 15.0
    # dominant-mode search band, high edge, Hz
    band_high: 1500.0
    # sub-bin peak interpolation: 'gaussian', 'quadratic' or 'none'
    interpolation: 'gaussian'
    # main-lobe half-width summed for the mode amplitude, bins
    lobe_bins: 2
    # fluctuation band-pass low edge, Hz
    bandpass_low: 20.0
    # fluctuation band-pass high edge, Hz
    bandpass_high: 1500.0
    # Butterworth order per band edge
    bandpass_order: 4
    # Gaussian kernel standard deviation of the mean pressure, s
    smoothing_sigma: 0.02
    # mean-pressure kernel: 'centred' or 'causal'
    smoothing_mode: 'centred'
    # window of the peak-to-peak / RMS, s (centred on the frame)
    amplitude_window: 0.1
    # mean pressure marking ignition (reference-curve alignment), Pa
    ignition_pressure: 2000000.0
    # samples below this are SENSOR_FAULT, Pa
    valid_min: -1000000.0
    # samples above this are SENSOR_FAULT, Pa
    valid_max: 200000000.0
    # number of predicted axial modes f_k = k a / (2 L)
    n_modes: 6
    # mode tracking: max frequency step within one track, Hz
    mode_tolerance: 15.0
    # first_index going back by more than this (s) starts a new record
    reset_backjump: 1.0
    # an oscillation within this fraction of f_1 of f_k is axial mode k
    axial_tolerance: 0.15
    # samples kept to refine an event at its close (edges, rates), s
    event_history: 6.0
    # relative half-bandwidth isolating an event oscillation (envelope)
    edge_bandwidth: 0.6
    # amplitude ratio p2p/mean entering PERTURBED
    perturbed_threshold: 0.02
    # amplitude ratio p2p/mean entering UNSTABLE
    unstable_threshold: 0.05
    # a level is left below (1 - hysteresis) x its entry threshold
    hysteresis: 0.2
    # a level change must persist this long, s
    min_duration: 0.05
    # OVERPRESSURE flag threshold, Pa
    overpressure: 20000000.0
    # DC_SHIFT flag at this |mean - reference| / reference
    dc_shift_threshold: 0.1
    # detection armed only above this mean pressure, Pa
    min_mean_pressure: 1000000.0
    # detection disarmed if a short (<= 20 ms) average in the frame is below (1 - max_drop) x mean
    max_drop: 0.3
    # quasi-steady time before detection is armed, s
    settle_time: 0.1
    # motor data file (name or path); empty = from /stand/firing
    motor: ''
    # propellant data file; empty = from /stand/firing or the motor file
    propellant: ''
    # publish /analysis/response (QSHOD response at the operating point, issue 4)
    publish_response: true
    # grain temperature T_i, K; NaN = from /stand/firing
    grain_temperature: .nan
    # DC-shift reference: 'model' (equilibrium pressure), 'bag' or 'none'
    reference: 'model'
    # nominal firing bag for reference 'bag'
    reference_bag: ''
    # pressure sensor of the reference bag (empty = first)
    reference_sensor: ''
    # publish /analysis/spectrum
    publish_spectrum: true
    # publish every n-th spectrum frame
    spectrum_every: 1
    # no block for this long after data = end of data (close events), s; 0 = never
    idle_timeout: 1.0
    # blocks arriving before /stand/firing are held this long for it (analysed whole with the motor reference), s; 0 = analyse at once
    firing_wait: 0.5
    # keep-last depth of the per-hop outputs (status, spectrum, mean pressure, response); 0 = 2 s of hops of 16 sensors
    output_depth: 0
