"""The diagnoser: every trained part of the pipeline as one thing that diagnoses new recordings.

core       the Diagnoser (recording in; window classes, fault intervals, reconstructed signals out)
files      its folder on disk (the models/ layout plus a versioned settings file), loaded safely
streaming  the same diagnosis fed a recording in chunks in time order
pyfunc     the MLflow pyfunc model, its signature, logging and registration with aliases
model_code the file MLflow logs that model from (models from code: no pickle in the model folder)
params     the `diagnoser:` section of params.yaml
report     the fault-interval table and the per-recording figure of `aerofdi diagnose`

Importing this package is cheap (params.yaml's typed view imports `params`); torch loads with `core`.
"""
