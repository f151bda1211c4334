# R-127: an unguided, fin-stabilised (statically stable) 127 mm rocket carrying the
# SPRM-01 motor, for the pitch-plane trajectory model of the paper's section II.
#
# provenance of each value:
#   paper        given in the paper's text (only D_R = 127 mm and "statically stable")
#   derived      computed from other values here or from the motor file (formula given)
#   illustrative chosen here, physically plausible, NOT from the paper: the paper's mass
#                data and aerodynamic Figs. 20-22 are not in its text. Edit freely.
#
# Stations are distances along the body axis from the nose tip, positive aft, m.
# Format: docs/flight.md ("Rocket data file").
name: R-127 (illustrative)
reference_diameter: 0.127      # m, D_R, paper; reference area S = pi D^2 / 4 (derived)
length: 2.90                   # m, illustrative (L/D ~ 23, like a 122 mm artillery rocket)
nozzle_exit_station: 2.90      # m, illustrative: nozzle exit at the tail
launcher:
  rail_length: 3.0             # m, illustrative: guided travel along the launch rail/tube
structure:                     # everything but the propellant: airframe, payload, motor case
  mass: 39.0                   # kg, illustrative (launch mass 60.0 kg with the grain)
  cg_station: 1.137            # m, illustrative (heavy payload forward; launch CG at 1.39 m)
  pitch_inertia: 30.0          # kg m^2 about its own CG, illustrative
propellant:
  # SPRM-01 grain (srm_stand data/motors/sprm01.yaml, dbp01.yaml): tube OD 0.100 m, bore
  # 0.036 m, length 1.92 m, density 1600 kg/m^3 -> pi/4 (0.1^2 - 0.036^2) 1.92 * 1600 = 21.0 kg.
  mass: 21.0                   # kg, derived (above)
  cg_station: 1.86             # m, illustrative: grain centre, motor in the aft section
  # Radius of gyration squared of the grain about its own CG, m^2:
  # L^2/12 + (R_o^2 + R_i^2)/4 = 1.92^2/12 + (0.05^2 + 0.018^2)/4, derived; kept constant
  # while the grain burns (the remaining mass shrinks, its distribution is similar).
  gyration_radius_sq: 0.3079
motor:
  file: sprm01                 # srm_stand motor data file (C_F and throat area for thrust from pressure)
  # Delivered specific impulse, s: mass flow = thrust / (g0 Isp). 209.5 s = total impulse of
  # the shipped nominal firing (43.15 kN s) / (g0 21.0 kg), derived; it agrees with the ideal
  # C_F c* / g0 = 1.53 * 1342 / g0 = 209.7 s of srm_stand.ballistics for SPRM-01/DBP-01
  # at 10 MPa (Ae/At 3.84), derived.
  specific_impulse: 209.5
  # Thrust misalignment (gas-dynamic asymmetry of the jet): angle of the thrust line to the
  # body axis, rad, and its lateral offset from the axis at the nozzle exit, m. Positive
  # values point the jet force to the +alpha side (nose-down moment). illustrative
  # (typical manufacturing tolerances of 1 mrad and 0.5 mm).
  # The deterministic flight (srm fly) uses these values as a fixed worst case; the
  # dispersion below centres the misalignment on the axis, its sign being unknown.
  misalignment_angle: 0.001
  misalignment_offset: 0.0005
dispersion:
  # Default input distributions of `srm fly dispersion` (Monte Carlo) and of the
  # one-at-a-time sensitivities (each input at mean -/+ 1 sigma). ALL illustrative:
  # typical orders of magnitude for an unguided artillery rocket, not measured for this
  # one; edit freely. Each entry: dist normal (mean, sigma) or uniform (mean, half_width,
  # 1-sigma = half_width / sqrt 3); mean 'nominal' = the deterministic flight's value
  # (rocket file or command line), 'measured' = the firing's grain temperature.
  misalignment_angle:    # rad, pitch-plane component (both signs): assembly tolerance of
    dist: normal         # nozzle and case, the 1 mrad of motor.misalignment_angle as sigma
    mean: 0.0
    sigma: 0.001
  misalignment_offset:   # m, lateral offset of the thrust line at the nozzle exit
    dist: normal
    mean: 0.0
    sigma: 0.0005
  structure_mass:        # kg (pitch inertia scaled with it): weighing/assembly spread, 0.5 %
    dist: normal
    mean: nominal
    sigma: 0.2
  drag_factor:           # multiplier of C_x: uncertainty of the semi-empirical
    dist: normal         # (Barrowman/DATCOM-style) drag estimate, ~10 % at 2 sigma
    mean: 1.0
    sigma: 0.05
  elevation_deg:         # deg: laying error of the launcher (~2 mil)
    dist: normal
    mean: nominal
    sigma: 0.1
  tipoff:                # rad/s, pitch rate given at rail exit (positive nose-up)
    dist: normal
    mean: 0.0
    sigma: 0.02
  wind_surface:          # m/s at the reference height, along the firing plane (+ tail wind)
    dist: normal
    mean: 0.0
    sigma: 3.0
  wind_profile:          # mean wind w(y) = w_s (max(y, 1 m) / y_ref)^exponent up to top
    kind: power          # (or kind: table with altitude_m: [...] and factor: [...])
    exponent: 0.143      # 1/7 (Hellmann exponent of neutral air over open terrain)
    reference_height: 10.0   # m (anemometer height, WMO standard)
    top: 1000.0          # m, factor constant above (top of the boundary layer)
  gust:                  # frozen gusts sum_k A_k cos(2 pi y / L_k + phi_k), rms sigma
    sigma: 1.0           # m/s rms (A_k ~ N(0, sigma sqrt(2/K)), phi_k uniform)
    wavelengths: [150.0, 400.0, 1200.0]   # m
  grain_temperature:     # K around the measured firing's T_i: conditioning band; thrust
    dist: uniform        # rescaled through srm_stand.ballistics (sigma_p law)
    mean: measured
    half_width: 5.0
  thrust_calibration:    # multiplier of the measured thrust: load-cell and DAQ calibration
    dist: normal         # (ISO 376 class 1 cell ~0.2 %, with the chain ~0.5 %)
    mean: 1.0
    sigma: 0.005
  thrust_noise:          # white noise added to every thrust sample, N; 'measured': the
    sigma: measured      # record's own noise (MAD of its second difference / sqrt 6)
    scale: 1.0
  # |alpha| beyond this, deg, counts the flight as unstable (over-limit incidence: the
  # aerodynamic tables end at 20 deg)
  unstable_alpha_deg: 20.0
aero:
  # Illustrative Barrowman/DATCOM-style estimates for a finned 127 mm rocket, NOT the
  # paper's Figs. 20-22 (not in its text). Built as
  #   C_A = C_x0(M)  (zero-lift drag incl. base drag; transonic rise at M 0.9-1.1)
  #   C_N = C_Nalpha(M) sin a cos a + 12 sin^2 a  (linear fin+nose lift, body cross-flow)
  #   C_x = C_A cos a + C_N sin a (drag),  C_z = C_N cos a - C_A sin a (lift)
  #   C_m = -[C_N,lin (x_cp(M) - x_ref) + C_N,cross (1.45 - x_ref)] / D   about x_ref
  # with C_x0 = 0.30 .. 0.62 .. 0.32, C_Nalpha = 10 .. 12 .. 6.3 /rad and
  # x_cp = 1.85 .. 1.91 .. 1.71 m over M = 0 .. 1 .. 3 (see docs/flight.md).
  # Tables are given for alpha >= 0; the body is axisymmetric, so C_x is even and C_z,
  # C_m odd in alpha. Rows: Mach; columns: alpha. No hole (NaN) allowed.
  moment_reference_station: 1.39   # m, x_ref: the CG at launch ((39.0 1.137 + 21.0 1.86) / 60.0, derived)
  mach: [0.0, 0.5, 0.8, 0.9, 1.0, 1.1, 1.2, 1.5, 2.0, 2.5, 3.0]
  alpha_deg: [0, 2, 4, 6, 8, 10, 15, 20]
  C_x:
    - [0.3000, 0.3125, 0.3519, 0.4207, 0.5212, 0.6552, 1.1449, 1.8612]   # M = 0
    - [0.3000, 0.3129, 0.3533, 0.4240, 0.5270, 0.6641, 1.1643, 1.8942]   # M = 0.5
    - [0.3200, 0.3337, 0.3767, 0.4515, 0.5602, 0.7046, 1.2289, 1.9900]   # M = 0.8
    - [0.4000, 0.4143, 0.4589, 0.5365, 0.6490, 0.7983, 1.3385, 2.1201]   # M = 0.9
    - [0.6000, 0.6148, 0.6609, 0.7408, 0.8567, 1.0101, 1.5641, 2.3630]   # M = 1
    - [0.6200, 0.6341, 0.6784, 0.7553, 0.8669, 1.0149, 1.5510, 2.3268]   # M = 1.1
    - [0.5800, 0.5933, 0.6351, 0.7079, 0.8139, 0.9547, 1.4671, 2.2123]   # M = 1.2
    - [0.5000, 0.5118, 0.5490, 0.6142, 0.7097, 0.8373, 1.3057, 1.9942]   # M = 1.5
    - [0.4200, 0.4300, 0.4619, 0.5183, 0.6017, 0.7140, 1.1314, 1.7542]   # M = 2
    - [0.3600, 0.3688, 0.3972, 0.4478, 0.5231, 0.6252, 1.0087, 1.5879]   # M = 2.5
    - [0.3200, 0.3280, 0.3539, 0.4004, 0.4701, 0.5651, 0.9248, 1.4733]   # M = 3
  C_z:
    - [0.0000, 0.3527, 0.7315, 1.1329, 1.5532, 1.9884, 3.1136, 4.2366]   # M = 0
    - [0.0000, 0.3632, 0.7523, 1.1639, 1.5941, 2.0389, 3.1861, 4.3272]   # M = 0.5
    - [0.0000, 0.3869, 0.7995, 1.2342, 1.6869, 2.1533, 3.3499, 4.5318]   # M = 0.8
    - [0.0000, 0.4015, 0.8286, 1.2775, 1.7440, 2.2236, 3.4500, 4.6554]   # M = 0.9
    - [0.0000, 0.4120, 0.8494, 1.3083, 1.7844, 2.2731, 3.5189, 4.7380]   # M = 1
    - [0.0000, 0.3938, 0.8133, 1.2545, 1.7134, 2.1854, 3.3930, 4.5802]   # M = 1.1
    - [0.0000, 0.3708, 0.7675, 1.1863, 1.6234, 2.0745, 3.2343, 4.3824]   # M = 1.2
    - [0.0000, 0.3283, 0.6828, 1.0603, 1.4571, 1.8694, 2.9411, 4.0172]   # M = 1.5
    - [0.0000, 0.2788, 0.5843, 0.9136, 1.2635, 1.6307, 2.5996, 3.5915]   # M = 2
    - [0.0000, 0.2460, 0.5191, 0.8165, 1.1354, 1.4727, 2.3737, 3.3100]   # M = 2.5
    - [0.0000, 0.2230, 0.4733, 0.7483, 1.0454, 1.3618, 2.2150, 3.1123]   # M = 3
  C_m:
    - [0.000, -1.270, -2.548, -3.827, -5.102, -6.365, -9.435, -12.304]   # M = 0
    - [0.000, -1.308, -2.624, -3.940, -5.251, -6.551, -9.707, -12.653]   # M = 0.5
    - [0.000, -1.457, -2.921, -4.384, -5.840, -7.281, -10.773, -14.025]   # M = 0.8
    - [0.000, -1.586, -3.178, -4.769, -6.350, -7.914, -11.699, -15.214]   # M = 0.9
    - [0.000, -1.721, -3.447, -5.170, -6.881, -8.573, -12.663, -16.454]   # M = 1
    - [0.000, -1.586, -3.178, -4.769, -6.350, -7.914, -11.699, -15.214]   # M = 1.1
    - [0.000, -1.431, -2.868, -4.305, -5.735, -7.151, -10.584, -13.782]   # M = 1.2
    - [0.000, -1.155, -2.318, -3.483, -4.646, -5.799, -8.608, -11.241]   # M = 1.5
    - [0.000, -0.864, -1.737, -2.616, -3.496, -4.372, -6.522, -8.559]   # M = 2
    - [0.000, -0.680, -1.370, -2.067, -2.769, -3.470, -5.203, -6.863]   # M = 2.5
    - [0.000, -0.561, -1.132, -1.712, -2.298, -2.886, -4.348, -5.765]   # M = 3
  # Pitch-damping derivative C_mq + C_malpha_dot, 1/rad, referred to omega D / (2 v), about
  # the CG; illustrative: ~ -2 C_Nalpha,fins ((x_fins - x_cg)/D)^2 with fins ~10 calibres
  # behind the CG, falling with the fins' supersonic lift slope.
  C_mq: [-1600, -1600, -1650, -1650, -1600, -1500, -1450, -1350, -1200, -1050, -950]
