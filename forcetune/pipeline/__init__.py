"""Orchestration of the workflow stages (excite, identify, tune, verify, report)."""
