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
      - src/aerofdi/contract.py
      - src/aerofdi/ingest.py
      - src/aerofdi/recordings.py
      - src/aerofdi/splits.py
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
      - src/aerofdi/normalise.py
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
