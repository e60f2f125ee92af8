# Each stage's src/ deps are every aerofdi module its command imports (transitively, package __init__s
# included) and its params the keys it reads: tests/test_stages.py fails on drift, and
# `python -m aerofdi.stages.deps aerofdi.stages.<stage>` prints what a stage should list.
stages:
  simulate:
    cmd: python -m aerofdi.stages.simulate
    deps:
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/contract.py
      - src/aerofdi/data/recordings.py
      - src/aerofdi/data/splits.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/paths.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/controller.py
      - src/aerofdi/rig/engine.py
      - src/aerofdi/rig/faults.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/rig/plant.py
      - src/aerofdi/rig/scenario.py
      - src/aerofdi/rig/sensors.py
      - src/aerofdi/rig/simulate.py
      - src/aerofdi/rig/throttle.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/simulate.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
      - src/aerofdi/workers.py
    params:
      - contract
      - faults
      - ingest.source
      - ingest.split
      - rig
    outs:
      - data/raw/virtual
  ingest:
    cmd: python -m aerofdi.stages.ingest
    deps:
      - data/raw
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/contract.py
      - src/aerofdi/data/ingest.py
      - src/aerofdi/data/recordings.py
      - src/aerofdi/data/splits.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/paths.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/ingest.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - ingest.source
      - ingest.split
    outs:
      - data/interim
    metrics:
      - reports/metrics/ingest.json:
          cache: false
  normalise:
    cmd: python -m aerofdi.stages.normalise
    deps:
      - data/interim
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/normalise.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    outs:
      - data/processed
      - models/scaler.json
  physics:
    cmd: python -m aerofdi.stages.physics
    deps:
      - data/interim
      - data/raw  # a user's YAML engine model lives here, tracked with the rig files
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/config.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/paths.py
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/physics/predict.py
      - src/aerofdi/physics/simulation.py
      - src/aerofdi/physics/virtual.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/controller.py
      - src/aerofdi/rig/engine.py
      - src/aerofdi/rig/faults.py
      - src/aerofdi/rig/linearise.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/rig/sensors.py
      - src/aerofdi/rig/simulate.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/physics.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - physics
      - tracking.experiment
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
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/figures.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/ambient.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/loss.py
      - src/aerofdi/predictor/metrics.py
      - src/aerofdi/predictor/model.py
      - src/aerofdi/predictor/module.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/predictor/plots.py
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/predictor/train.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/train_predictor.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - predictor
      - tracking.experiment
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
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/benchmark/__init__.py
      - src/aerofdi/benchmark/scoring.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/injection.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/residuals.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/ambient.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/model.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/faults.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/residuals.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - faults
      - predictor.predict
      - predictor.trainer.threads
      - residuals.baseline
      - residuals.injection
      - residuals.window
    outs:
      - data/residuals
    metrics:
      - reports/metrics/residuals.json:
          cache: false
  classify:
    foreach: [N1, N2, P31, P6, T25, PH]
    do:
      cmd: python -m aerofdi.stages.classify ${item}
      deps:
        - data/residuals
        - src/aerofdi/__init__.py
        - src/aerofdi/atomic.py
        - src/aerofdi/channels.py
        - src/aerofdi/classifier/__init__.py
        - src/aerofdi/classifier/augment.py
        - src/aerofdi/classifier/cnn.py
        - src/aerofdi/classifier/features.py
        - src/aerofdi/classifier/metrics.py
        - src/aerofdi/classifier/params.py
        - src/aerofdi/classifier/plots.py
        - src/aerofdi/classifier/training.py
        - src/aerofdi/classifier/windows.py
        - src/aerofdi/config.py
        - src/aerofdi/diagnoser/__init__.py
        - src/aerofdi/diagnoser/params.py
        - src/aerofdi/figures.py
        - src/aerofdi/frames.py
        - src/aerofdi/paths.py
        - src/aerofdi/predictor/__init__.py
        - src/aerofdi/predictor/params.py
        - src/aerofdi/retrain/__init__.py
        - src/aerofdi/retrain/params.py
        - src/aerofdi/rig/__init__.py
        - src/aerofdi/rig/params.py
        - src/aerofdi/schema.py
        - src/aerofdi/stages/__init__.py
        - src/aerofdi/stages/classify.py
        - src/aerofdi/studies/__init__.py
        - src/aerofdi/studies/params.py
        - src/aerofdi/tracking.py
      params:
        - classifier
        - residuals
        - tracking.experiment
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
  calibrate:
    cmd: python -m aerofdi.stages.calibrate
    deps:
      - data/interim
      - models/scaler.json
      - models/linear_model.yaml
      - models/predictor
      - models/cnn/N1
      - models/cnn/N2
      - models/cnn/P31
      - models/cnn/P6
      - models/cnn/T25
      - models/cnn/PH
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/benchmark/__init__.py
      - src/aerofdi/benchmark/scoring.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/cnn.py
      - src/aerofdi/classifier/features.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/reconstruction.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/contract.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/calibration.py
      - src/aerofdi/diagnoser/core.py
      - src/aerofdi/diagnoser/files.py
      - src/aerofdi/diagnoser/monitor.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/physics/predict.py
      - src/aerofdi/physics/simulation.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/ambient.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/model.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/calibrate.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - diagnoser
      - predictor.predict
      - residuals
      - tracking.experiment
    outs:
      - models/monitor.json
    metrics:
      - reports/metrics/calibrate.json:
          cache: false
  register:
    cmd: python -m aerofdi.stages.register
    deps:
      - models/monitor.json
      - models/scaler.json
      - models/linear_model.yaml
      - models/predictor
      - models/cnn/N1
      - models/cnn/N2
      - models/cnn/P31
      - models/cnn/P6
      - models/cnn/T25
      - models/cnn/PH
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/cnn.py
      - src/aerofdi/classifier/features.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/reconstruction.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/contract.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/core.py
      - src/aerofdi/diagnoser/files.py
      - src/aerofdi/diagnoser/model_code.py
      - src/aerofdi/diagnoser/monitor.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/diagnoser/pyfunc.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/physics/predict.py
      - src/aerofdi/physics/simulation.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/ambient.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/model.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/stages/__init__.py
      - src/aerofdi/stages/register.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - diagnoser
      - predictor.predict
      - residuals
      - tracking
    outs:
      - models/registered.json:
          cache: false
