"""Scenarios: the frozen data model, TOML loading with one-line errors, writing, the field reference."""
