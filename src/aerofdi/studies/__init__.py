"""Comparison studies: the stages of studies/dvc.yaml (`dvc repro studies/dvc.yaml`), not of the pipeline's."""
