"""Trajectory planners: polynomial references, time-optimal PCTOM / PTPTOM, TOPP-RA baseline."""
