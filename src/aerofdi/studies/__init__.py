"""Comparison studies run on demand (`aerofdi study ...`), not in every `dvc repro`: they train many models."""
