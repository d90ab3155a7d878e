"""Fabrication: a design rendered to its cut files, prints, fold model and BUILD.md. Imports model and store."""
