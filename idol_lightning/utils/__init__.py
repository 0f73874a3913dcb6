"""Run plumbing: instantiation from config, run metadata, logging helpers."""
