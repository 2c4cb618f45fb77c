"""What a scene is made of: the object and robot catalogues, the URDF reader, shipped shapes,
rest poses, grasp reach and limits, resolving specs against their files, per-episode variation."""
