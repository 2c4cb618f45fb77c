"""What sensors read from: the renderers and each object's sensing surface."""
