"""Evaluation as Habitat does it: episodes, per-episode records, resumable results folders, tables."""
