"""PyBullet backend, registered as ``"pybullet"`` (the only package that imports pybullet)."""

from .backend import PyBulletBackend

__all__ = ["PyBulletBackend"]
