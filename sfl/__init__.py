"""The Symbolic Form Language: parsing SFL text and lowering it to JAX.

This package knows nothing about particles, YAML or files. See :mod:`sfl.parser` (text ->
tree), :mod:`sfl.evaluator` (tree -> JAX values at trace time), :mod:`sfl.registry` (the
vocabulary interface filled by :mod:`operators`).
"""

from .ast import Equation as Equation
from .ast import Expression as Expression
from .ast import to_text as to_text
from .errors import NauticleError as NauticleError
from .errors import SFLArgumentError as SFLArgumentError
from .errors import SFLError as SFLError
from .errors import SFLShapeError as SFLShapeError
from .errors import SFLSyntaxError as SFLSyntaxError
from .errors import UnknownFunctionError as UnknownFunctionError
from .errors import UnknownSymbolError as UnknownSymbolError
from .evaluator import Context as Context
from .evaluator import Val as Val
from .evaluator import evaluate_expression as evaluate_expression
from .parser import parse as parse
from .parser import parse_equation as parse_equation
from .standalone import evaluate as evaluate
