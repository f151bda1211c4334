# Outcome of one computed flight (srm_flight, paper section II, Figs. 23-26), published
# once per firing when the ballistic phase has been completed to impact. SI units, angles
# in rad. d_* fields: this flight minus the nominal reference flight (same elevation),
# valid only when has_reference is true (NaN otherwise).

std_msgs/Header header

# Launch elevation theta_0, rad.
float64 elevation
# Range X (downrange distance at impact, y = 0), m; apogee (maximum y), m.
float64 range
float64 apogee
# Speed at burnout, m/s; burnout time since ignition, s.
float64 burnout_speed
float64 burnout_time
# Maximum |alpha| in free flight, rad.
float64 max_alpha
# Time of flight from ignition to impact, s.
float64 flight_time
# Speed when the rocket leaves the launch rail, m/s; time of rail exit, s.
float64 rail_exit_speed
float64 rail_exit_time
# Total impulse of the thrust used, N s.
float64 total_impulse
# Static margin > 0 over the whole flight (centre of pressure behind the CG).
bool statically_stable

bool has_reference
float64 d_range
float64 d_apogee
float64 d_burnout_speed
float64 d_max_alpha
float64 d_flight_time
float64 d_rail_exit_speed

# Rocket data file and the thrust source (topic or file) of this flight and of the reference.
string rocket
string thrust_source
string reference_source

# Whether this flight can be trusted (issue 9). COMPLETE: the thrust record began before
# ignition, had no gap and ended with a burnout. INCOMPLETE: it began after ignition, had a
# gap, or stopped before burnout (the stream went silent, the graph stopped); the numbers
# above are then those of a shortened flight and status_reason says why.
uint8 STATUS_COMPLETE = 0
uint8 STATUS_INCOMPLETE = 1
uint8 status
string status_reason

# Initial critical period (issue 13, paper's conclusions): from rail exit until the
# incidence response to a unit tip-off disturbance has decayed to 1/e of its peak, s;
# the first full pitching-oscillation period of that response, s (NaN: not computed);
# burn_exceeds_critical_period: burnout - rail exit > critical_period (the paper's
# recommendation for the motor designer).
float64 critical_period
float64 pitch_period
bool burn_exceeds_critical_period
# Thrust misalignment flown, rad and m (positive: thrust line turned to the +alpha side,
# nose-down pitching moment in the firing plane).
float64 misalignment_angle
float64 misalignment_offset

# Dispersion around the measured thrust (srm_flight.dispersion, rocket file's
# distributions), computed after burnout: the summary is published first without it
# (has_dispersion false) and again with it. Impact range mean and sigma, m; the central
# interval holding dispersion_confidence of the impacts along the firing plane, m;
# fractions of the samples unstable (|alpha| over the limit) and not completed.
bool has_dispersion
uint32 dispersion_samples
float64 dispersion_confidence
float64 range_mean
float64 range_sigma
float64 safety_range_low
float64 safety_range_high
float64 apogee_mean
float64 apogee_sigma
float64 max_alpha_q99865
float64 fraction_unstable
float64 fraction_not_completed
