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

from .errors import CapacityError as CapacityError
from .errors import CaseError as CaseError
from .errors import DivergenceError as DivergenceError
from .errors import GradientError as GradientError
from .errors import NauticleError as NauticleError
from .errors import ResumeError as ResumeError
from .errors import StaticParameterError as StaticParameterError
from .fit import FitResult as FitResult
from .fit import Target as Target
from .fit import fit as fit
from .fit import read_target as read_target
from .rollout import Rollout as Rollout
from .rollout import fixed_dt_form as fixed_dt_form
from .scene import Scene as Scene
from .scene import load as load
from .state import State as State
from .sweep import SweepResult as SweepResult
from .sweep import sweep as sweep
from .xla import jit as jit
