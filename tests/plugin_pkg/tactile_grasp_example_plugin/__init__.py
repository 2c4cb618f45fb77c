"""Example tactile-grasp plugin, found through entry points only (see ``pyproject.toml``).

This package imports nothing on its own: the library imports each module the first time its
entry is looked up by name, so ``import tactile_core`` stays free of it (and of pybullet).
"""
