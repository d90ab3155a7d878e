"""A quasi-static granular-media simulator of the crawler, built on resistive force theory."""
