# The comparison studies: `dvc repro studies/dvc.yaml` (the default `dvc repro` is the pipeline alone).
# DVC decides what to recompute, as for the pipeline: a stage reruns when its code, params or data change.
# The matrix axes come from params.yaml's `studies:` grids; every command runs from the repository root
# (`wdir: ..`), so paths are spelt as in ../dvc.yaml. Each stage's src/ deps are every aerofdi module its
# command imports and its params the keys it reads (tests/test_stages.py fails on drift;
# `python -m aerofdi.stages.deps aerofdi.studies.<module>` prints them). studies/README.md says more.
vars:
  - ../params.yaml:studies
stages:
  # One training of the predictor study per variant x seed x size.
  predictors:
    matrix:
      variant: ${studies.predictors.variants}
      seed: ${studies.predictors.seeds}
      size: ${studies.predictors.sizes}
    wdir: ..
    cmd: python -m aerofdi.studies.train ${item.variant} ${item.seed} ${item.size}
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/scores.py
      - src/aerofdi/studies/threads.py
      - src/aerofdi/studies/tracking.py
      - src/aerofdi/studies/train.py
      - src/aerofdi/tracking.py
    params:
      - predictor
      - tracking.experiment
    outs:
      - studies/predictors/${item.variant}-${item.seed}-${item.size}
  # reports/predictor_comparison.{json,md} and its figures, from the grid's trainings.
  predictors_report:
    wdir: ..
    cmd: python -m aerofdi.studies.predictors
    deps:
      - studies/predictors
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
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/loss.py
      - src/aerofdi/predictor/metrics.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/predictor/plots.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/predictors.py
      - src/aerofdi/studies/provenance.py
      - src/aerofdi/studies/scores.py
      - src/aerofdi/studies/targets.py
      - src/aerofdi/studies/tracking.py
      - src/aerofdi/tracking.py
    params:
      - predictor.mono
      - predictor.priors
      - predictor.steps
      - predictor.window
      - studies.predictors
      - tracking.experiment
    outs:
      - reports/predictor_comparison.json:
          cache: false
      - reports/predictor_comparison.md:
          cache: false
      - reports/figures/predictor_study:
          cache: false
  # A linear model of the virtual rig (n points, made to err if asked): the model, its predictions, its error.
  physics_model:
    matrix:
      model: ${studies.physics.models}   # a mapping: the matrix runs over its names
    wdir: ..
    cmd: python -m aerofdi.studies.physics_model ${item.model}
    deps:
      - data/interim
      - data/processed
      - models/scaler.json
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
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/physics/predict.py
      - src/aerofdi/physics/simulation.py
      - src/aerofdi/physics/virtual.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/loss.py
      - src/aerofdi/predictor/metrics.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/physics_model.py
      - src/aerofdi/studies/scores.py
    params:
      - predictor.mono
      - predictor.priors
      - predictor.window
      - rig.pla
      - studies.physics.models
    outs:
      - studies/physics/models/${item.model}
  # One training of the physics study: a variant on one of its models.
  physics_train:
    matrix:
      model: ${studies.physics.models}
      variant: ${studies.physics.variants}
      seed: ${studies.physics.seeds}
    wdir: ..
    cmd: python -m aerofdi.studies.train ${item.variant} ${item.seed} full --model ${item.model}
    deps:
      - data/processed
      - models/scaler.json
      - studies/physics/models/${item.model}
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/scores.py
      - src/aerofdi/studies/threads.py
      - src/aerofdi/studies/tracking.py
      - src/aerofdi/studies/train.py
      - src/aerofdi/tracking.py
    params:
      - predictor
      - tracking.experiment
    outs:
      - studies/physics/runs/${item.model}-${item.variant}-${item.seed}
  # reports/physics_comparison.{json,md}.
  physics_report:
    wdir: ..
    cmd: python -m aerofdi.studies.physics
    deps:
      - studies/physics/models
      - studies/physics/runs
      - studies/predictors         # lstm_data's full-size seeds: the data-only baseline of every model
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
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/data.py
      - src/aerofdi/predictor/loss.py
      - src/aerofdi/predictor/metrics.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/physics.py
      - src/aerofdi/studies/provenance.py
      - src/aerofdi/studies/scores.py
      - src/aerofdi/studies/targets.py
      - src/aerofdi/studies/tracking.py
      - src/aerofdi/tracking.py
    params:
      - predictor.steps
      - studies.physics
      - studies.predictors
      - tracking.experiment
    outs:
      - reports/physics_comparison.json:
          cache: false
      - reports/physics_comparison.md:
          cache: false
  # A residual source's windows of every sensor, cut where the reference's (pgnn) are.
  diagnosis_windows:
    matrix:
      source: ${studies.diagnosis.sources}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.sources ${item.source}
    deps:
      - data/residuals
      - data/processed
      - data/physics
      - models/scaler.json
      - models/linear_model.yaml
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
      - src/aerofdi/predictor/predict.py
      - src/aerofdi/predictor/train.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/faults.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/sources.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/threads.py
    params:
      - classifier.cnn.context
      - contract
      - faults
      - predictor
      - residuals
    outs:
      - studies/diagnosis/windows/${item.source}
  # PCA and t-SNE maps of a source's test windows, for the report.
  diagnosis_maps:
    matrix:
      source: ${studies.diagnosis.sources}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.maps ${item.source}
    deps:
      - studies/diagnosis/windows/${item.source}
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/plots.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/maps.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
    outs:
      - reports/figures/diagnosis_study/${item.source}:
          cache: false
  # Row <source>_cnn on one sensor, and likewise for the SVM and the random forest.
  diagnosis_cnn:
    matrix:
      source: ${studies.diagnosis.cnn}
      sensor: ${studies.diagnosis.sensors}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.cnn ${item.source} ${item.sensor}
    deps:
      - studies/diagnosis/windows/${item.source}/${item.sensor}
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/augment.py
      - src/aerofdi/classifier/cnn.py
      - src/aerofdi/classifier/features.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/training.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/cnn.py
      - src/aerofdi/studies/diagnosis/evaluate.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/threads.py
    params:
      - classifier
    outs:
      - studies/diagnosis/outcomes/${item.source}_cnn/${item.sensor}.json
  diagnosis_svm:
    matrix:
      source: ${studies.diagnosis.svm}
      sensor: ${studies.diagnosis.sensors}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.svm ${item.source} ${item.sensor}
    deps:
      - studies/diagnosis/windows/${item.source}/${item.sensor}
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/augment.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/svm.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/evaluate.py
      - src/aerofdi/studies/diagnosis/svm.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
    params:
      - classifier.augment_signs
      - classifier.seed
      - studies.svm
    outs:
      - studies/diagnosis/outcomes/${item.source}_svm/${item.sensor}.json
  diagnosis_rf:
    matrix:
      source: ${studies.diagnosis.rf}
      sensor: ${studies.diagnosis.sensors}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.rf ${item.source} ${item.sensor}
    deps:
      - studies/diagnosis/windows/${item.source}/${item.sensor}
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/augment.py
      - src/aerofdi/classifier/features.py
      - src/aerofdi/classifier/forest.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/evaluate.py
      - src/aerofdi/studies/diagnosis/rf.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
    params:
      - classifier.augment_signs
      - classifier.outlier_k
      - classifier.seed
      - studies.rf
    outs:
      - studies/diagnosis/outcomes/${item.source}_rf/${item.sensor}.json
  # The Kalman filter bank on one sensor, on the readings, scored on the reference windows.
  diagnosis_kf_bank:
    matrix:
      sensor: ${studies.diagnosis.sensors}
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.kf_bank ${item.sensor}
    deps:
      - data/residuals
      - data/processed
      - models/scaler.json
      - models/linear_model.yaml
      - studies/diagnosis/windows/pgnn/${item.sensor}
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/augment.py
      - src/aerofdi/classifier/kalman.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
      - src/aerofdi/data/__init__.py
      - src/aerofdi/data/normalise.py
      - src/aerofdi/diagnoser/__init__.py
      - src/aerofdi/diagnoser/params.py
      - src/aerofdi/frames.py
      - src/aerofdi/paths.py
      - src/aerofdi/physics/__init__.py
      - src/aerofdi/physics/linear_model.py
      - src/aerofdi/physics/model_file.py
      - src/aerofdi/physics/predict.py
      - src/aerofdi/physics/simulation.py
      - src/aerofdi/predictor/__init__.py
      - src/aerofdi/predictor/params.py
      - src/aerofdi/retrain/__init__.py
      - src/aerofdi/retrain/params.py
      - src/aerofdi/rig/__init__.py
      - src/aerofdi/rig/params.py
      - src/aerofdi/schema.py
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/evaluate.py
      - src/aerofdi/studies/diagnosis/kf_bank.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
    params:
      - studies.kalman
    outs:
      - studies/diagnosis/outcomes/kf_bank/${item.sensor}.json
  # reports/diagnosis_comparison.{json,md}, from the grid's (row, sensor) outcomes.
  diagnosis_report:
    wdir: ..
    cmd: python -m aerofdi.studies.diagnosis.report
    deps:
      - studies/diagnosis/outcomes
      - reports/figures/diagnosis_study
      - src/aerofdi/__init__.py
      - src/aerofdi/atomic.py
      - src/aerofdi/channels.py
      - src/aerofdi/classifier/__init__.py
      - src/aerofdi/classifier/augment.py
      - src/aerofdi/classifier/metrics.py
      - src/aerofdi/classifier/params.py
      - src/aerofdi/classifier/windows.py
      - src/aerofdi/config.py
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnosis/__init__.py
      - src/aerofdi/studies/diagnosis/evaluate.py
      - src/aerofdi/studies/diagnosis/report.py
      - src/aerofdi/studies/diagnosis/windows.py
      - src/aerofdi/studies/layout.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/provenance.py
      - src/aerofdi/studies/tracking.py
      - src/aerofdi/tracking.py
    params:
      - classifier
      - residuals
      - studies.diagnosis
      - tracking.experiment
    outs:
      - reports/diagnosis_comparison.json:
          cache: false
      - reports/diagnosis_comparison.md:
          cache: false
  # The pipeline's diagnoser on whole recordings: detection delays, false alarms per hour, reconstruction.
  diagnoser:
    wdir: ..
    cmd: python -m aerofdi.studies.diagnoser
    deps:
      - data/interim
      - models/scaler.json
      - models/linear_model.yaml
      - models/predictor
      - models/cnn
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
      - src/aerofdi/studies/__init__.py
      - src/aerofdi/studies/diagnoser.py
      - src/aerofdi/studies/params.py
      - src/aerofdi/studies/provenance.py
      - src/aerofdi/tracking.py
    params:
      - contract
      - diagnoser
      - predictor.predict
      - residuals
      - studies.diagnoser.split
    outs:
      - reports/diagnoser_evaluation.json:
          cache: false
      - reports/diagnoser_evaluation.md:
          cache: false
