"""Experiments: one module per result (the perception demo for now)."""
