# The tiny profile: the whole pipeline in about a minute, for tests and a first look.
# Overrides of params.yaml; apply in a scratch clone with `aerofdi profile profiles/tiny.yaml`.
rig:
  duration_s: 60
  warmup_s: 5
  faults_per_recording: 2
  recordings_per_fault: {train: 1, val: 1, test: 1, holdout: 1}
  healthy_recordings: {train: 2, val: 1, test: 1, holdout: 1}
faults:
  duration_s: {min: 15, max: 20}
residuals:
  window: 200
  stride: 25
  normal_stride: 100
  injection: {top_up: 1}     # one event per (sensor, type) and split here: no copies, a minute kept
  baseline: {seconds: 4}     # before the tiny rig's first fault (rig.warmup_s 5)
classifier:
  max_steps: 40
  val_every: 20
  trainer: {threads: 1}       # tiny networks: one thread is faster, and tests may share the cores
predictor:
  steps: 20
  val_every: 10
  network: {hidden: [32, 16], dropout: [0.2, 0.1], fc: 16}
  mono: {levels: 3, span: 0.5, share: 0.25, every: 1, start: 5, probe_windows: 32}
  trainer: {threads: 1}
studies:                     # tiny grids: every kind of study stage, each method and source once
  predictors: {variants: [pgnn_lstm], seeds: [0, 1], sizes: [800, full]}
  physics: {variants: [pgnn_lstm], seeds: [0]}   # on every model of params.yaml
  diagnosis: {sensors: [N1, N2], cnn: [pgnn], svm: [lstm_data], rf: [physics]}
  rf: {n_estimators: 20}
