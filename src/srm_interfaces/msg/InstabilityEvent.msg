# One instability zone of one sensor, published when it closes (srm_analysis,
# /analysis/events). Times are record times, s (t = 0 at the record's first sample).

# stamp: acquisition time of the event's end.
std_msgs/Header header

string sensor_id
uint32 event_id

# Highest level reached (InstabilityStatus.PERTURBED or UNSTABLE).
uint8 level

float64 start
float64 end
builtin_interfaces/Time start_stamp
builtin_interfaces/Time end_stamp

# Largest amplitude ratio (peak-to-peak / mean) in the event, its time, s, the dominant
# frequency then, Hz, and the peak-to-peak, Pa, and mean pressure, Pa, at that frame.
float64 peak_amplitude_ratio
float64 peak_time
float64 peak_frequency
float64 peak_to_peak
float64 mean_pressure_at_peak
# Median dominant frequency over the event's frames, Hz.
float64 median_frequency

# Largest DC shift (signed, by magnitude) of the smoothed mean from the reference: Pa and relative.
float64 max_dc_shift
float64 max_dc_shift_relative

# Nearest predicted axial mode to peak_frequency: k (0 if none) and f_k, Hz.
uint8 nearest_mode
float64 nearest_mode_frequency

# OR of InstabilityStatus flags seen during the event; frames in the event.
uint16 flags
uint32 frames

# Why it closed: "level" (back to STABLE), "transient" (tail-off), "end_of_data", "shutdown",
# "new_record".
string close_reason

# Refined when the event closes (srm_analysis.envelope): start/end above are the times the
# envelope of the event's own oscillation crosses edge_threshold (p2p/mean; 0.02 PERTURBED,
# 0.05 UNSTABLE) when edge_method is "envelope", else the frame-based times ("frames");
# detect_start/detect_end: the frame-based times, s. Growth and decay rates of the envelope,
# 1/s (NaN: not measurable); limit-cycle peak-to-peak / mean; frequency drift, Hz/s. What
# the oscillation is: "axial" (mode nearest_mode), "bulk" (non-acoustic bulk / L*
# oscillation below the first axial mode), "unidentified" or "unknown" (no predicted modes).
string edge_method
float64 edge_threshold
float64 detect_start
float64 detect_end
float64 growth_rate
float64 decay_rate
float64 limit_amplitude_ratio
float64 frequency_drift
string mode_kind
