"""Fin outlines: the A–D library, parametric fin families, traced outlines and the fin mount."""
