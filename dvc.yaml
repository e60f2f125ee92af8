stages:
  simulate:
    cmd: python -m aerofdi.stages.simulate
    deps:
      - src/aerofdi/rig
      - src/aerofdi/stages/simulate.py
    params:
      - rig
      - faults
      - contract.sensor_range
      - ingest.source
      - ingest.split
    outs:
      - data/raw/virtual
  ingest:
    cmd: python -m aerofdi.stages.ingest
    deps:
      - data/raw
      - src/aerofdi/data/contract.py
      - src/aerofdi/data/ingest.py
      - src/aerofdi/data/recordings.py
      - src/aerofdi/data/splits.py
      - src/aerofdi/stages/ingest.py
    params:
      - contract
      - ingest
    outs:
      - data/interim
    metrics:
      - reports/metrics/ingest.json:
          cache: false
  normalise:
    cmd: python -m aerofdi.stages.normalise
    deps:
      - data/interim
      - src/aerofdi/data/normalise.py
      - src/aerofdi/stages/normalise.py
    outs:
      - data/processed
      - models/scaler.json
  physics:
    cmd: python -m aerofdi.stages.physics
    deps:
      - data/interim
      - data/raw  # a user's YAML engine model lives here, tracked with the rig files
      - src/aerofdi/physics
      - src/aerofdi/rig
      - src/aerofdi/stages/physics.py
    params:
      - physics
      - contract.sensor_range
    outs:
      - data/physics
      - models/linear_model.yaml
    metrics:
      - reports/metrics/physics.json:
          cache: false
  train_predictor:
    cmd: python -m aerofdi.stages.train_predictor
    deps:
      - data/processed
      - data/physics
      - models/scaler.json
      - models/linear_model.yaml
      - src/aerofdi/predictor
      - src/aerofdi/stages/train_predictor.py
    params:
      - predictor
    outs:
      - models/predictor
      - reports/figures/predictor:
          cache: false
    metrics:
      - reports/metrics/predictor.json:
          cache: false
  residuals:
    cmd: python -m aerofdi.stages.residuals
    deps:
      - data/processed
      - data/physics
      - models/scaler.json
      - models/predictor
      - src/aerofdi/classifier/injection.py
      - src/aerofdi/classifier/residuals.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/stages/residuals.py
    params:
      - residuals.injection
      - faults
      - contract.sensor_range
      - predictor.predict
    outs:
      - data/residuals
  classify:
    foreach: [N1, N2, P31, P6, T25, PH]
    do:
      cmd: python -m aerofdi.stages.classify ${item}
      deps:
        - data/residuals
        - src/aerofdi/classifier/augment.py  # the modules the CNN's training and scoring read
        - src/aerofdi/classifier/cnn.py
        - src/aerofdi/classifier/metrics.py
        - src/aerofdi/classifier/params.py
        - src/aerofdi/classifier/plots.py
        - src/aerofdi/classifier/windows.py
        - src/aerofdi/stages/classify.py
      params:
        - residuals
        - classifier
      outs:
        - models/cnn/${item}
        - reports/figures/cnn_${item}:
            cache: false
      metrics:
        - reports/metrics/cnn_${item}.json:
            cache: false
      plots:
        - reports/plots/cnn_${item}_confusion.csv:
            cache: false
            template: confusion
            x: actual
            y: predicted
        - reports/plots/cnn_${item}_training.csv:
            cache: false
            x: step
            y: val/balanced_accuracy
  register:
    cmd: python -m aerofdi.stages.register
    deps:
      - models/scaler.json
      - models/linear_model.yaml
      - models/predictor
      - models/cnn/N1
      - models/cnn/N2
      - models/cnn/P31
      - models/cnn/P6
      - models/cnn/T25
      - models/cnn/PH
      - src/aerofdi/diagnoser
      - src/aerofdi/stages/register.py
    params:
      - diagnoser
      - tracking.registered_model
      - residuals.window
      - predictor.predict
      - contract
    outs:
      - models/registered.json:
          cache: false
