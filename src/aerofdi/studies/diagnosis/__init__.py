"""The diagnosis study: every diagnoser on the same windows of the same splits (the paper's Tables 6 and 7).

A row is a method (what calls each window) on a residual source (what the readings are compared with):
`<source>_<method>` for the classifiers, and the Kalman filter bank (`kf_bank`), scored as a detector.
Windows are chosen once per sensor on the reference source's residuals (the pipeline's PGNN residuals, by
its labelling rule) and cut at the same places from every source, so two rows differ only in residual and
method. In studies/dvc.yaml: `diagnosis_windows@<source>` cuts them (`diagnosis_maps@<source>` draws them),
`diagnosis_<method>@<source>-<sensor>` scores one row on one sensor, `diagnosis_report` writes the comparison.

Extension point: a new method is a module here whose `main(source, sensor)` calls `evaluate.run_row` with
its `Method`, a list of sources under `studies.diagnosis` and a matrix stage in studies/dvc.yaml.
"""
