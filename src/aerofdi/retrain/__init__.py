"""Scheduled retraining: `aerofdi retrain --incoming DIR` takes in new rig files and gates the new model.

lock    one retrain at a time (`.aerofdi/retrain.lock`, a kernel lock that dies with its process)
intake  validate every incoming file, skip those the dataset holds, copy the rest into a dated batch
score   a diagnoser's windows against the labels of recordings: balanced accuracy per sensor
gate    champion against challenger on the frozen holdout; the decision, recorded in the registry,
        an MLflow run and `reports/retrain.json`
vcs     the `dvc` and `git` commands a retrain runs
run     the whole retrain in order, its dry run and its summary

Importing this package is cheap (params.yaml's typed view imports `params`).
"""


class RetrainError(RuntimeError):
    """A retrain that cannot go on; the message says why and what to do."""
