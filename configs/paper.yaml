# seatctl default configuration: the seat, damper and controllers of Feng et al. (2025),
# "Adaptive Backstepping Control with Time-Delay Compensation for MR-Damper-Based Vehicle
# Seat Suspension", run against the simulated plant. SI units everywhere.
# Every key is validated; `seatctl ... --set section.key=value` overrides any of them.

plant:
  mass_kg: 60.0            # seated mass M
  delay_s: 0.040           # transport delay tau_p (the paper's measured 40 ms)
  current_lag_s: 0.010     # coil + fluid time constant tau_mr (0 = off)
  substeps: 4              # RK4 sub-steps per 1 ms tick
  geometry:                # paper Table 1, at static equilibrium with 60 kg
    l_bc_m: 0.33
    l_bf_m: 0.14
    l_be_m: 0.21
    alpha_deg: 35.26
    beta_deg: 81.24
    gamma_deg: 39.60
    theta_g_deg: 13.56
    phi_deg: 8.10
    mu: 0.1
  spring:                  # air spring, axial (paper eq. 9)
    k1_n_m: 68900.0
    k2_n_m2: 50100.0
    k3_n_m3: 8782400.0
    k4_n: 35.0
    c_r_ns_m: 500.0
  damper:                  # tanh model, axial; fitted to the paper's 216.6 N / 1151.9 N peaks
    b1: 100.0              # N
    k1: 446.6              # N/A
    b2: 1078.6             # N s/m
    k2: 223.3              # N s/(m A)
    alpha3: 30.0           # s/m
    k: 3.0                 # 1/s
    f0: 5.0                # N
    inverse_guard: 1.0     # N/A: |k1 m + k2 n| below this -> 0 A

sensors:                   # what the simulated plant's sensors add
  noise_acc_seat_m_s2: 0.02
  noise_acc_base_m_s2: 0.02
  noise_rel_disp_m: 0.00005
  bias_acc_seat_m_s2: 0.0
  bias_acc_base_m_s2: 0.0
  quant_acc_m_s2: 0.0
  quant_rel_disp_m: 0.0
  seed: -1                 # -1: derived from excitation.seed

estimator:
  hp_corner_hz: 0.1        # DC-blocking integrators (phase-compensated)
  rel_crossover_hz: 4.0    # relative velocity: rel_disp below, integrated accel above
  offset_window_s: 0.25    # seat at rest at activation: sensor offsets measured

controller:
  name: abcc               # passive, skyhook, abc, abcc, abcc-paper
  passive_current_a: 0.0
  # Gains measured to work on this plant with the estimator and the 40 ms + 10 ms
  # actuator in the loop (README, "Controllers"); the paper's values are in comments.
  i_min_a: 0.2             # bias current of abc / abcc (paper: none)
  k1: 30.0                 # paper: 10
  k2: 30.0                 # paper: 10
  r: 0.001
  mass_min_kg: 50.0
  mass_max_kg: 110.0
  mass_init_kg: 80.0
  tau_c_s: 0.100           # prediction window of abcc / integral window of abcc-paper (paper: 0.040)
  backoff_start_hz: 3.5    # abcc backs its current off above this relative-motion frequency
  backoff_end_hz: 5.0      # ... down to 0 A here
  backoff_window_s: 1.0
  predict_filter_hz: 100.0 # abcc: low-pass of the accelerations it predicts with
  release_rate_a_s: 12.0   # abcc: its current falls at most this fast (A/s); 0 = no limit
  release_rate_backoff_a_s: 100.0  # ... plus this much per unit of back-off
  # Seated-mass identification (abcc): least squares on M x'' = F(q, q', I_a), both sides
  # band-passed, with the commands played through the actuator the law assumes.
  abcc_theta: identified   # identified: theta^ = 1/M^; adaptive: the paper's law (abc, abcc-paper)
  mass_forget_s: 30.0      # memory of the least squares
  mass_band_low_hz: 0.5
  mass_band_high_hz: 10.0
  mass_min_excitation_m_s2: 0.05  # band-passed seat acc. r.m.s. below which M^ holds
  model_delay_s: -1.0      # actuator delay the laws assume; -1 = plant.delay_s
  model_lag_s: -1.0        # coil time constant the laws assume; -1 = plant.current_lag_s
  # abcc backs off to 0 A where a model of the free seat (with M^) rides better than the
  # held one: r.m.s. ratio of their Wk-weighted accelerations over a window.
  passive_gate: true
  passive_gate_window_s: 4.0
  passive_gate_decide_s: 1.0  # no decision in the first second after a reset
  passive_gate_start: 0.95    # the gate starts to close below this ratio ...
  passive_gate_end: 0.88      # ... and is closed (0 A) here
  backoff_mass_ref_kg: 0.0 # >0 scales backoff_start/end_hz by sqrt(this / M^); off (see README)
  l1: 0.05
  l2: 0.03
  n1: 0.005
  n2: 0.02
  d1: 200.0
  d2: 200.0
  c1: 0.02
  c2: 0.1
  eps10_hz: 0.3            # paper: 1.0
  eps20_hz: 2.0

excitation:
  name: em3                # harmonic, sweep, bump, em1..em9, file:PATH
  seed: 1
  duration_s: 60.0
  amplitude_m: 0.008
  frequency_hz: 2.0
  sweep_start_hz: 0.1
  sweep_end_hz: 5.0
  bump_height_m: 0.010
  bump_start_s: 1.38
  bump_width_s: 0.40
  taper_s: 0.5

metrics:
  skip_s: 2.0
  mtvv_window_s: 1.0

watchdog:
  i_max_a: 2.0             # never above 2.0 A, enforced in code
  stale_age_s: 0.005       # newest sample older than this on the host's clock -> 0 A
  stall_periods: 10        # loop 10 periods behind its plan (kill -STOP, a suspended VM)
                           # -> 0 A, queued samples dropped, law and filters restarted
  rearm_ticks: 20
  acc_limit_m_s2: 50.0
  rel_disp_limit_m: 0.075
  overrun_limit: 10

runtime:
  period_s: 0.001
  clock: real              # real, virtual
  pacing: clock            # clock, input
  spin_s: 0.0002
  rt_priority: 0
  cpu: -1
  lock_memory: false
  freeze_gc: true
  status_interval_s: 5.0
  input_timeout_s: 0.005   # input pacing: longest wait for one sample (never past stale)
  # Live telemetry for `seatctl scope` on a local Unix socket (real clock only); auto =
  # $RUNTIME_DIRECTORY, /run/seatctl, $XDG_RUNTIME_DIR or /tmp/seatctl-UID; "" = off.
  telemetry_socket: auto

recorder:
  flush_interval_s: 0.5

backend:
  name: sim

bound:                     # `seatctl bound`: the clairvoyant optimum of a case
  block_s: 0.005           # the plan holds each current this long (whole control periods)
  max_iterations: 400      # L-BFGS-B iterations of each refinement
  screen_iterations: 20    # iterations every start plan gets before the best is refined
  tolerance: 1.0e-5        # a search ends when FW-RMS gains less than this in 10 iterations
