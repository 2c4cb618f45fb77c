"""MuJoCo backend, registered as ``"mujoco"`` (the only package that imports mujoco)."""

from .backend import MujocoBackend

__all__ = ["MujocoBackend"]
