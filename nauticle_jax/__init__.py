"""nauticle-jax: a differentiable, general-purpose particle engine in JAX.

Scenes are YAML files with free-form SFL equations (see the README). The public API:

* :func:`load` — read, validate and compile a scene into a :class:`Scene`
  (``scene.params``, ``scene.state``, pure ``scene.step(params, state)``, ``scene.run(...)``);
* :func:`sweep` — every combination of parameter values as one vmapped program;
* the error hierarchy rooted at :class:`NauticleError`.
"""

__version__ = "0.1.0"

from .errors import (CapacityError as CapacityError, CaseError as CaseError,
                     DivergenceError as DivergenceError, NauticleError as NauticleError,
                     ResumeError as ResumeError, StaticParameterError as StaticParameterError)
from .scene import Scene as Scene, load as load
from .state import State as State
from .sweep import SweepResult as SweepResult, sweep as sweep
