"""The exception hierarchy shared by the language and the engine.

Every error a user can cause derives from :class:`NauticleError`. Language errors carry the SFL
source text and the character span they refer to, and render a caret line under it::

    SFL syntax error in equations[2] 'acc0': unexpected ')'
      a = -1/rho*sph_G11(p,m,rho,Wp52220,h))
                                           ^
      expected an operator (+ - * / ^ : %) or the end of the expression

The engine adds *where* the text came from (file, YAML path, equation name) with
:meth:`SFLError.located`, without changing the message itself.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class NauticleError(Exception):
    """Root of every error that is the user's to fix (bad scene, bad input, divergence)."""

    exit_code = 2

    def __str__(self) -> str:  # the CLI prints str(error) and nothing else
        return self.render()

    def render(self) -> str:
        """The full message shown to a user."""
        return super().__str__()


def closest(name: str, candidates: Iterable[str], n: int = 1) -> list[str]:
    """The candidates closest to ``name`` (case-insensitive first, then by edit similarity)."""
    candidates = sorted(set(candidates))
    exact_ci = [c for c in candidates if c.lower() == name.lower() and c != name]
    if exact_ci:
        return exact_ci[:n]
    lowered = {c.lower(): c for c in candidates}
    found = difflib.get_close_matches(name.lower(), list(lowered), n=n, cutoff=0.6)
    return [lowered[f] for f in found]


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` or an empty string when nothing is close."""
    best = closest(name, candidates)
    return f" (did you mean '{best[0]}'?)" if best else ""


class SFLError(NauticleError):
    """An error in a piece of SFL text, pointing at the offending characters."""

    kind = "SFL error"

    def __init__(
        self,
        message: str,
        text: str | None = None,
        start: int | None = None,
        end: int | None = None,
        hint: str | None = None,
        where: str | None = None,
    ):
        super().__init__(message)
        self.message = message
        self.text = text
        self.start = start
        self.end = end
        self.hint = hint
        self.where = where

    @classmethod
    def covering(
        cls, expr, message: str, where: str | None = None, hint: str | None = None
    ) -> SFLError:
        """An error of this class whose caret covers all of ``expr`` (an Expression)."""
        return cls(message, expr.text, expr.root.span[0], expr.root.span[1], hint, where=where)

    def located(self, where: str) -> SFLError:
        """Return this error with a description of where the text came from (set once)."""
        if self.where is None:
            self.where = where
        return self

    def with_source(self, text: str, start: int, end: int) -> SFLError:
        """Attach source text and span if the error has none yet."""
        if self.text is None:
            self.text, self.start, self.end = text, start, end
        return self

    def caret_lines(self) -> list[str]:
        """The source line holding the error and a caret line under the span."""
        if self.text is None or self.start is None:
            return []
        text = self.text
        start = max(0, min(self.start, len(text)))
        end = self.end if self.end is not None else start + 1
        end = max(start + 1, min(end, len(text) + 1))
        line_start = text.rfind("\n", 0, start) + 1
        line_end = text.find("\n", start)
        if line_end < 0:
            line_end = len(text)
        line = text[line_start:line_end]
        col = start - line_start
        width = max(1, min(end, line_end + 1) - start)
        return ["  " + line, "  " + " " * col + "^" * width]

    def render(self) -> str:
        head = self.kind
        if self.where:
            head += f" in {self.where}"
        lines = [f"{head}: {self.message}"]
        lines += self.caret_lines()
        if self.hint:
            lines.append("  " + self.hint)
        return "\n".join(lines)


class SFLSyntaxError(SFLError):
    """The text is not a well-formed SFL expression or equation."""

    kind = "SFL syntax error"


class UnknownSymbolError(SFLError):
    """A name that is neither a constant, variable, field nor built-in symbol."""

    kind = "Unknown symbol"


class UnknownFunctionError(SFLError):
    """A call to a function that SFL does not know."""

    kind = "Unknown function"


class SFLShapeError(SFLError):
    """Operand shapes that an operator or function cannot combine."""

    kind = "Shape error"


class SFLArgumentError(SFLError):
    """A function called with the wrong number or kind of arguments."""

    kind = "Argument error"


class ArgumentProblem(Exception):
    """Raised by a function implementation; the evaluator turns it into an SFL error with a caret.

    ``arg`` is the index of the argument to point at (None: the whole call); ``shape`` selects
    :class:`SFLShapeError` instead of :class:`SFLArgumentError`.
    """

    def __init__(self, message: str, arg: int | None = None, shape: bool = True):
        super().__init__(message)
        self.message = message
        self.arg = arg
        self.shape = shape
