"""Helpers: argument checks, transforms, atomic writes, the registry type. Imports nothing of the
core."""
