"""The physics protocol: the backend Protocol and its state, graded node layouts, stiffness
calibration."""
