"""Rig data before any model sees it: the contract, rig files, ingestion and its split, the scaler.

contract    what a rig file must hold, and the problems it reports (file, column, row)
recordings  reading and writing rig files (CSV, Parquet, MAT, TDMS), and validating them
ingest      a whole source validated and split by recording
splits      the stable split rule (a hash of the recording id)
normalise   the z-score scaler fitted on healthy training samples
"""
