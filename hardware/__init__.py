"""The physical side of chelonia: servo profiles, printed horns, servo bus, camera reward, resets."""
