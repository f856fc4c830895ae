"""Missions: MAVLink items (:mod:`.items`), building them from a trajectory, validating them,
and their file formats (:mod:`.formats`)."""
