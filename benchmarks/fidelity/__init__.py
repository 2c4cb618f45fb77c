"""A physics reference for the squeeze of the catalogue objects between the gripper's pads.

:mod:`.fem` is a small-strain linear-elastic finite-element solver on tetrahedra (linear or
quadratic) with unilateral contact against rigid flat pads; :mod:`.meshes` builds the graded,
symmetry-reduced meshes of the box and the round cylinder; :mod:`.reference` turns both into
force against compression and contact-width curves (``python -m benchmarks.fidelity``).
The engines are compared against these curves, not only against each other
(:mod:`.engines`: ``python -m benchmarks.fidelity.engines``).
"""
