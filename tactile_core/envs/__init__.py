"""The gymnasium env and what runs on it: observation assembly, scripted policies, wrappers,
seeded evaluation."""
