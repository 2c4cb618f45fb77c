"""The deformable-object grasp benchmark of the paper (see ``python -m benchmarks.grasp``)."""
