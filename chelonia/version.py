"""The version of chelonia: stored with every design's files, every run and every report."""

__version__ = "0.1.0"
