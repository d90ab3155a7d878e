"""The function side of chelonia: periodic policies, GrouPS and its peers, environments, the runner."""
