"""The Symbolic Form Language: parsing SFL text and lowering it to JAX.

This package knows nothing about particles, YAML or files. See :mod:`sfl.parser` (text ->
tree), :mod:`sfl.evaluator` (tree -> JAX values at trace time), :mod:`sfl.registry` (the
vocabulary interface filled by :mod:`operators`).
"""

from .ast import Equation as Equation, Expression as Expression, to_text as to_text
from .errors import (NauticleError as NauticleError, SFLArgumentError as SFLArgumentError,
                     SFLError as SFLError, SFLShapeError as SFLShapeError,
                     SFLSyntaxError as SFLSyntaxError, UnknownFunctionError as UnknownFunctionError,
                     UnknownSymbolError as UnknownSymbolError)
from .evaluator import Context as Context, Val as Val, evaluate_expression as evaluate_expression
from .parser import parse as parse, parse_equation as parse_equation
from .standalone import evaluate as evaluate
