"""Every registered backend through the conformance kit (tactile_core.testing), one test per
backend x check: the Protocol's interface and the physics (gravity, deformation, the force and
speed clamps, carrying, crushing, reloading, determinism, the divergence contract).

The kit uses only the PhysicsBackend Protocol, so a new engine registered before collection
(by decorator or entry point) is checked here without any change to this file.
"""

from __future__ import annotations

import pytest

from tactile_core import backend_names
from tactile_core.testing import backend_checks, run_backend_check

# tests/kinematic_backend.py: the env tests' closed-form backend, registered by the modules
# that use it; it has no physics by design (a rigid object), so it is not an engine to certify.
NOT_ENGINES = frozenset({"kinematic"})
BACKENDS = [name for name in backend_names() if name not in NOT_ENGINES]
CHECKS = [name for name, _ in backend_checks()]


@pytest.mark.parametrize("check", CHECKS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_conformance(backend: str, check: str) -> None:
    run_backend_check(backend, check)
