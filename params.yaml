# The virtual rig: the embedded default data source (used when ingest.source is "virtual").
rig:
  seed: 20231
  holdout_seed: 90731        # the frozen holdout set is drawn from its own seed
  duration_s: 300            # length of each recording
  warmup_s: 20               # no fault before the engine has settled
  pla: {min: 45, max: 60}    # throttle range of the PLA profiles (the paper's)
  faults_per_recording: 3    # on different sensors, at different times
  recordings_per_fault: {train: 5, val: 2, test: 2, holdout: 3}   # per (sensor, fault type)
  healthy_recordings: {train: 8, val: 2, test: 2, holdout: 72}   # holdout: the gate's 55 healthy sensor-hours
  plant:                     # the engine on the rig: a production unit, not the nominal engine the physics model is
    nominal: false           # true: the nominal engine on the standard day (the physics model's own plant)
    seed: 5171               # the unit's production scatter, drawn once per rig
    scatter:                 # off nominal, uniform; efficiency and flow capacity of fan, HPC, HPT and LPT
      efficiency: {min: -0.03, max: 0.01}
      flow: {min: -0.03, max: 0.01}
      inertia: {min: -0.1, max: 0.1}      # LP and HP spools
      volume: {min: -0.1, max: 0.1}       # the P31 and P6 plenums' time constants
    deterioration: {efficiency: -0.02, flow: -0.015}   # per 1000 running hours, every component
    campaign_hours: {min: 0.0, max: 200.0}   # running hours a recording starts at, uniform over the campaign
  ambient:                   # fan inlet, recorded as T2 (K) and P2 (kPa); off the ISA day, per recording
    t2_k: {min: -15.0, max: 15.0}
    p2_kpa: {min: -5.0, max: 5.0}
    wander: {t2_k: 1.0, p2_kpa: 0.2, tau_s: 120.0}   # slow change within a recording (std, time constant)
  transducers:               # relative to the reading
    white: {N1: 0.0025, N2: 0.0025, P31: 0.003, P6: 0.003, T25: 0.002, PH: 0.003}   # N1: the paper's 0.25 %
    coloured: {N1: 0.0005, N2: 0.0005, P31: 0.001, P6: 0.001, T25: 0.0015, PH: 0.001}   # low-frequency part
    coloured_tau_s: 5.0
    adc_bits: 14             # quantisation over each measuring range
    lag_s: {T25: 0.6}        # the sheathed thermocouple
    inputs_white: 0.0005     # actuator position transducers

# The fault injector, shared by the virtual rig and open-loop injection into rig data.
faults:
  bias: {min: 0.005, max: 0.05}         # relative to the reading; both signs
  drift: {min: 0.005, max: 0.05}        # reached at the end of the fault
  spike: {min: 0.005, max: 0.05}
  spike_rate: 0.03                      # share of samples in the interval that spike
  periodic: {min: 0.005, max: 0.05}
  periodic_hz: {min: 0.5, max: 10.0}
  duration_s: {min: 30, max: 60}

# The rig-data contract.
contract:
  sample_rate_hz: 40
  rate_tolerance: 0.02       # relative tolerance on each time step
  sensor_range:              # measuring range; short circuit reads its min, open circuit its max
    N1: {min: 0, max: 12000}
    N2: {min: 0, max: 16000}
    P31: {min: 0, max: 3000}
    P6: {min: 0, max: 600}
    T25: {min: 200, max: 700}
    PH: {min: 0, max: 600}
  plausible:                 # readings outside these must carry a fault label
    N1: {min: 3000, max: 11800}
    N2: {min: 6000, max: 15500}
    P31: {min: 150, max: 2900}
    P6: {min: 101, max: 580}
    T25: {min: 250, max: 650}
    PH: {min: 101, max: 580}
    LM: {min: 0, max: 20}
    D8: {min: 300, max: 560}
    A1: {min: -40, max: 20}
    A2: {min: -50, max: 20}
    T2: {min: 223, max: 333}      # optional ambient inputs: -50 .. +60 degC at the fan inlet
    P2: {min: 70, max: 110}

ingest:
  source: virtual            # "virtual", or a directory of rig files (under data/raw/ for DVC to track it)
  split:                     # shares of recordings, by a hash of the recording id; holdout/ folders are always holdout
    val: 0.2
    test: 0.2
    holdout: 0.0
    salt: aerofdi-split-v1

physics:
  model: virtual             # "virtual" linearises the rig; else the path of an aerofdi-linear-model YAML
  operating_pla: [47.5, 52.5, 57.5]   # linearisation points of the virtual rig, blended by LM (issue 8's note: 3x
                                      # less physics error than mid-range alone, and better residuals on validation,
                                      # on the nominal plant; on the production unit the unit and the day dominate
                                      # and 1, 3 or 5 points differ by 3 %: studies/physics/models, session 16)
# The physics-guided predictor (PGNN) and its baselines, one variant at a time.
predictor:
  variant: pgnn_lstm         # lstm_data | lstm_hybrid | pgnn_dnn | pgnn_lstm | pgnn_lstm_paper
  seed: 0
  steps: 800                 # optimiser steps; chosen with w_phy on validation RMSE (see issue 3's note)
  val_every: 100             # steps between validations; the best val/rmse checkpoint is kept
  train_samples: null        # cap on healthy training samples (null: all); the study's "paper" size is 5300
  train_segments: 4          # ... taken as this many fault-free stretches of different recordings (more where too short)
  network: {hidden: [128, 64], dropout: [0.2, 0.1], fc: 50}     # Table 3
  optimiser: {lr: 0.005, decay: 0.2, period: 250}              # x0.2 every 250 steps (the paper: 125 of 400)
  window: {length: 240, stride: 120, burn_in: 40, batch_size: 32, val_batch_size: 256}
  loss: {w_phy: 1.0, labels: healthy, consistency: envelope, lam: auto, lam_max: 2.0, reading_units: 0.0}   # MSE + w_phy |Y - Y_phy|^2 + lam R_mono; lam auto = std(Y)/std(Y_hat)
  #                          reading_units: each sensor's MSE error in its spread (0, z) or as a share of its mean reading (1): P31's
  #                          slow validation error 0.457 % of its reading at 0, 0.377 at 0.5, 0.351 at 1 (T25's 0.154, 0.168, 0.305);
  #                          validation detection 0.857, 0.857, 0.786 (session 33; docs/pipeline.md)
  #                          labels: healthy, a reading is a label only where every sensor is normal; sensor, wherever
  #                          its own sensor is: val RMSE 0.0387 against 0.0481, but the monitor calibrated on it
  #                          raised 0.290 false alarms per sensor-hour on the aged engine against 0.077 (session 25)
  #                          w_phy 1.0 against 0.1 on 3-point physics: val RMSE 0.0533 against 0.0555 (issue 8's note)
  #                          consistency (the residual PGNNs'): envelope, on faulty samples whose inputs leave the
  #                          labelled range, against unlabelled, on every faulty sample: val RMSE 0.0486 against
  #                          0.0519 on 3-point physics, 0.218 against 0.297 on the poorer model (seed 0; session 18)
  mono: {levels: 3, span: 0.5, share: 0.25, every: 4, start: 50, probe_windows: 256, check_levels: 7, check_span: 1.0}
  priors:                    # checked against the linear model's steady-state gains before training
    - {output: N1, input: LM, sign: 1}
    - {output: P6, input: LM, sign: 1}
    - {output: T25, input: LM, sign: 1}
    - {output: P6, input: D8, sign: -1}
  force_priors: false
  trainer: {accelerator: cpu, devices: 1, strategy: auto, precision: 32, num_nodes: 1, threads: 2}
  #                          threads: torch CPU threads; 2 on 2 idle cores: 0.115 s a step against 0.176 at 1
  predict: {chunk: 2000, warmup: 200, batch_chunks: 64}

# Residual windows: the classifiers' samples.
residuals:
  window: 500                # samples per window (the paper's 1 x 500 input; 12.5 s at 40 Hz)
  stride: 50                 # between fault windows
  normal_stride: 250         # between normal windows: healthy data is plentiful
  drift_k: 1.0               # a drift window counts once its deviation > k x the healthy residual spread
  drift_probe: 20            # samples at a window's start averaged to measure that deviation
  injection:                 # recordings without fault labels (real rig data) get open-loop injected faults
    mode: auto               # auto: inject when no recording carries a fault label; off: never
    per_recording: 2         # faults per recording, in disjoint time slots
    warmup_s: 20             # no fault before this
    top_up: 2                # labelled rigs: events per (sensor, type) in train and val, injected where fewer
    seed: 41
  baseline:                  # each recording's healthy residual level, removed before the classifiers
    seconds: 15              # learnt over the first seconds (taken as healthy; 0: off), then held
    limit: 0.2               # the most it removes (normalised): a fault there from the start still shows
    gain: false              # and the recording's own gain on its operating point, learnt as it runs, a window behind;
    #                          on: 0.010 false alarms per sensor-hour against 0.053 but isolation -2.8 points (seed 1607)
    gain_prior_s: 10.0       # its ridge towards no gain: seconds of unit departure of the prediction

# One classifier per sensor: the CNN (PGNN-CNN).
classifier:
  cnn:                       # LeNet-style 1-D CNN, Table 4 as we read it
    filters: [6, 16]
    kernel: 5
    pool: 2
    hidden: 120
    dropout: 0.5
    scaling: raw             # raw residual; "window": standardised window plus its mean and log-std
    context: none            # beside the residual: none, residuals (the other five), prediction (its own); docs/pipeline.md
    features: true           # the head also sees the forest's window features (val BA 0.912 against 0.874, 1-point physics)
  outlier_k: 3.0             # window features (CNN head, forest): share beyond k healthy spreads, isolated outliers beyond k noise sds
  learning_rate: 0.001       # Adam
  max_steps: 2000            # optimiser steps (the paper's 2000 iterations)
  batch_size: 64
  val_every: 100             # steps between validation checks; the best val balanced accuracy is kept
  patience: null             # validation checks without improvement before stopping; null: no early stop
  seed: 7
  class_weights: inverse     # Eq. 16's w_i: inverse training frequency (mean weight 1); "none": all 1
  trainer:
    accelerator: cpu
    devices: 1
    deterministic: true
    threads: 2               # torch CPU threads: 9.8 ms a step against 12.1 at 1, on 2 idle cores (a busy core: use 1)
  augment_signs: false       # also train on negated windows (not short/open circuit)

# The registered diagnoser (stage `register`, `aerofdi diagnose`, `mlflow models serve`).
diagnoser:
  stride: 40                 # samples between window starts: 1 s, so a fed second completes one window
  monitor:                   # windows and readings to alarms (stage `calibrate` fits it on validation)
    raise_windows: 3         # windows in a row over the sensor's threshold (fault probability) raise an alarm
    clear_windows: 5         # windows in a row under it clear it
    pinned_samples: 3        # samples at an end of the measuring range: a short or open circuit
    range_margin: 0.002      # of the range's span: how near an end counts as at it
    false_alarm_budget: 0.1  # per sensor-hour of healthy validation: the lowest threshold within it is taken
    thresholds: [0.5, 0.9, 0.99, 0.999, 0.9999, 0.99999]   # fault probabilities calibration chooses from
    frozen_margin: 2.0       # equal readings in a row beyond this x the longest healthy run: stuck
    min_frozen_samples: 8
    grace_s: 2.0             # after a labelled fault's end, an alarm is still that fault's
    unknown_rate: 0.05       # share of validation's fault events each unknown rule may call "unknown"
    signature_events: 5      # correctly typed validation events (all sensors) a type's signature floor needs
    loop_sensors: [N1, N2]   # the sensors the rig's controller reads (the virtual rig's: both spool speeds)
    settle_s: 10.0           # while one is pinned or frozen and this long after, other sensors raise no alarm
    gain_prior: 0.5          # a bias or drift must depart from the level before it moved with the operating
                             # point: prior std of the predictor's gain error in that fit (0: the level held)
    level_by_shape: true     # bias or drift: the shape (a step, a ramp) that fits the onset the closer, not
                             # the windows' vote
    operating_point_first: true  # the departure's fit: what the operating point explains (within the gain
                             # prior) first, the fault's shape on what is left (false: both together)
    departure_per_sensor: true   # a sensor whose healthy validation running departs further than all six
                             # sensors' pooled gets its own, higher departure floors (never lower ones)
    unknown_spread: true     # an event that would be unknown raises no alarm unless its residual, beyond the
                             # operating point, moves more than healthy validation running's 1 - unknown_rate
    causal: true             # a window event raises its alarm at the first window at which its course so far
                             # passes the rules above (false: judged on its whole course, dated at the raise)
    spike:                   # fast path: a residual sample far off its running median, its neighbours quiet
      budget: 0.01           # false spike alarms per sensor-hour that healthy validation's extrapolated tail
                             # allows (0: no spike path)
      tail: 0.01             # the exponential tail is fitted to healthy validation's largest 1 % of deviations
      median_samples: 7      # the running median a sample deviates from (a step or a dropout moves it too)
      guard_samples: 10      # the neighbours either side whose median deviation must be quiet (a tone or a
      guard: 2.0             # noise burst moves them all): within this x healthy running's; 0.25 s to tell
      lone: 0.4              # the two samples beside it deviate less than this share of it (a tone's peak is wide)
      gap_s: 10.0            # spikes closer than this are one event (a spiking fault spikes now and then)
      levels: 8              # equal-count bins of the prediction over which healthy running's deviation scale is
                             # taken: a transducer's noise grows with its reading (1: one scale throughout)

tracking:
  experiment: aerofdi        # the MLflow experiment every run of the project goes to
  registered_model: aerofdi-diagnoser   # every `register` adds a version (alias challenger; the first also champion)

# `aerofdi retrain`'s gate (read by no stage): the challenger becomes champion only if, on the frozen
# holdout recordings diagnosed whole, its isolation (labelled events on the right sensor and type) drops at
# most isolation_tolerance and its false alarms per healthy sensor-hour rise at most false_alarm_tolerance.
retrain:
  isolation_tolerance: 0.05
  false_alarm_tolerance: 0.5
  resamples: 1000            # whole holdout recordings resampled for the change's 95 % interval (reported)

# The comparison studies (studies/dvc.yaml, `dvc repro studies/dvc.yaml`; no pipeline stage reads this).
# Their grids expand studies/dvc.yaml's matrix stages: a training or a (row, sensor) each.
studies:
  predictors:                # every variant x seed x size, on the pipeline's split
    variants: [lstm_data, lstm_hybrid, pgnn_dnn, pgnn_lstm, pgnn_lstm_paper]
    seeds: [0, 1, 2, 3, 4]
    sizes: [5300, 20000, 100000, full]   # healthy training samples (5300: the paper's training set); full: all of them
  physics:                   # named linear models of the virtual rig, and the variants trained on each
    models:                  # points: n at the centres of n equal slices of rig.pla; gain, lag: made to err
      1pt: {points: 1, gain: 1.0, lag: 1.0}
      3pt: {points: 3, gain: 1.0, lag: 1.0}
      5pt: {points: 5, gain: 1.0, lag: 1.0}
      poorer: {points: 1, gain: 0.5, lag: 2.0}  # gains halved, time constants doubled: 2.1 x 3pt's val error
    variants: [pgnn_lstm, pgnn_lstm_paper, lstm_hybrid]
    seeds: [0, 1, 2]
  diagnosis:                 # rows: a method on a residual source, all on the same windows; plus kf_bank
    sensors: [N1, N2, P31, P6, T25, PH]
    sources: [pgnn, lstm_data, physics]   # pgnn: the pipeline's residuals, whose windows every row shares
    cnn: [pgnn, lstm_data, physics]       # the sources each method is scored on
    svm: [pgnn]
    rf: [pgnn, physics]
  diagnoser:
    split: holdout           # whose whole recordings the pipeline's diagnoser is run over
  svm:                       # the diagnosis study's references
    C: 10.0
    gamma: scale
    downsample: 1            # block mean over this many samples; 1: the raw window
    compress: true           # robust scaling + asinh first: circuit faults must not set the scale
    max_train: 20000         # cap on training windows (RBF fit grows as n^2), stratified and seeded
  rf:                        # the random-forest reference diagnoser on handcrafted window features
    n_estimators: 300
    max_depth: null          # null: grow until the leaves are pure
    min_samples_leaf: 1
  kalman:                    # the Kalman filter bank, the diagnosis study's reference detector (kf_bank)
    q_scale: 0.001           # process noise per sample, in units of each state's spread; chosen on validation
    threshold_quantile: 0.995  # of the statistic over training windows that end before any fault
