"""nauticle-jax: a differentiable, general-purpose particle engine in JAX.

Scenes are YAML files with free-form SFL equations (see the README). The public API:

* :func:`load` — read, validate and compile a scene into a :class:`Scene`
  (``scene.params``, ``scene.state``, pure ``scene.step(params, state)``, ``scene.run(...)``);
* :func:`sweep` — every combination of parameter values as one vmapped program;
* :class:`Rollout` and :func:`fit` — differentiable observables of a run, and fitting
  constants to a measured time series;
* :func:`jit` — ``jax.jit`` with the engine's CPU compiler options (use it for your own
  ``jax.jit(jax.grad(...))`` of a rollout: on the CPU it is about 3x faster);
* the error hierarchy rooted at :class:`NauticleError`.
"""

__version__ = "0.1.0"

from .errors import (CapacityError as CapacityError, CaseError as CaseError,
                     GradientError as GradientError,
                     DivergenceError as DivergenceError, NauticleError as NauticleError,
                     ResumeError as ResumeError, StaticParameterError as StaticParameterError)
from .scene import Scene as Scene, load as load
from .state import State as State
from .sweep import SweepResult as SweepResult, sweep as sweep
from .rollout import Rollout as Rollout, fixed_dt_form as fixed_dt_form
from .fit import FitResult as FitResult, Target as Target, fit as fit, read_target as read_target
from .xla import jit as jit
