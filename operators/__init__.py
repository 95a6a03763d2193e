"""The SFL vocabulary: every function, operator and built-in constant, in one registry.

``REGISTRY`` is the standard vocabulary: importing this package installs it as
:func:`sfl.registry.default_registry` (the language layer imports nothing from here). Each
module adds its part through a ``register(registry)`` function; ``nauticle functions`` prints
the result. What an operator needs from the engine is declared with the requirement objects
of :mod:`operators.requirements`.
"""

from sfl.registry import Registry, install_default

from . import (
    arithmetic,
    collision,
    cones,
    crowd,
    dem,
    integrators,
    laws,
    logic,
    md,
    probes,
    random,
    reductions,
    sph,
    tensor,
    vortex,
)
from .kernels import KERNELS

BOUNDARY_CODES = {"periodic": 0, "symmetric": 1, "cutoff": 2}


def build_registry() -> Registry:
    """A fresh registry holding the whole standard vocabulary."""
    reg = Registry()
    modules = (
        arithmetic,
        tensor,
        logic,
        random,
        integrators,
        reductions,
        sph,
        laws,
        md,
        dem,
        collision,
        probes,
        vortex,
        crowd,
        cones,
    )
    for module in modules:
        module.register(reg)
    reg.constant("pi", 3.141592653589793, "pi")
    reg.constant("true", 1.0, "1")
    reg.constant("false", 0.0, "0")
    for name, code in BOUNDARY_CODES.items():
        reg.constant(name, float(code), f"boundary type code {code}")
    reg.constant("ASCII", 0.0, "output_format code 0")
    reg.constant("BINARY", 1.0, "output_format code 1")
    for k in KERNELS:
        reg.constant(k.name, float(k.id), f"kernel selector {k.id}: {k.family}, {k.dim}-D")
    reg.unsupported.update(
        {
            "div": "'div' and 'grad' are reserved but were never implemented in the original; "
            "use the SPH operators sph_D00 ... sph_D or sph_G00 ... sph_G",
            "grad": "'div' and 'grad' are reserved but were never implemented in the original; "
            "use the SPH operators sph_G00 ... sph_G or sph_D00 ... sph_D",
            "hysteron": "the Preisach relay 'hysteron' (which writes into its argument) is not "
            "provided",
            "int1": "int1 was removed from the original; write euler(x, xdot, dt) instead",
        }
    )
    return reg


REGISTRY = build_registry()
install_default(REGISTRY)


def default_registry() -> Registry:
    """The standard vocabulary (``REGISTRY``)."""
    return REGISTRY


__all__ = ["REGISTRY", "build_registry", "default_registry", "BOUNDARY_CODES"]
