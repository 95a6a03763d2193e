"""Engine errors: one hierarchy rooted at :class:`sfl.errors.NauticleError`.

A :class:`CaseError` names the file, the line and the YAML path
(``simulation.case.workspace.fields[3]``); a :class:`DivergenceError` names the step, the
time, the field and the first bad particle. The command line prints ``str(error)`` and exits
with ``error.exit_code``.
"""

from __future__ import annotations

from sfl.errors import NauticleError, SFLError

__all__ = [
    "NauticleError",
    "SFLError",
    "CaseError",
    "CapacityError",
    "DivergenceError",
    "StaticParameterError",
    "ResumeError",
    "GradientError",
]


class CaseError(NauticleError):
    """Something wrong in a scene file (structure, types, values, referenced files)."""

    def __init__(
        self,
        message: str,
        file: str | None = None,
        line: int | None = None,
        path: str | None = None,
        hint: str | None = None,
    ):
        super().__init__(message)
        self.message, self.file, self.line, self.path, self.hint = message, file, line, path, hint

    def render(self) -> str:
        where = ""
        if self.file:
            where = self.file + (f":{self.line}" if self.line else "")
        elif self.line:
            where = f"line {self.line}"
        head = "Scene error" if where or self.path else ""
        if where:
            head += f" in {where}"
        if self.path:
            head += f" at {self.path}"
        text = f"{head}: {self.message}" if head else self.message
        if self.hint:
            text += f"\n  {self.hint}"
        return text


class StaticParameterError(NauticleError):
    """A constant that decides shapes or step counts was asked to be swept or differentiated."""


class CapacityError(NauticleError):
    """A fixed-capacity buffer (neighbours, ghosts, particles, output rows) ran out."""


class ResumeError(NauticleError):
    """A run cannot be resumed from the given output folder."""


class GradientError(NauticleError):
    """A gradient cannot be computed as asked (non-differentiable loop, non-finite result)."""


class DivergenceError(NauticleError):
    """A carried value became NaN or infinite, or a scene's ``invariant`` failed."""

    exit_code = 3

    def __init__(
        self,
        step: int | None,
        time: float | None,
        field: str,
        particle: int | None,
        detail: str = "",
        saved: str | None = None,
        invariant: bool = False,
    ):
        self.step, self.time, self.field, self.particle = step, time, field, particle
        self.detail, self.saved, self.invariant = detail, saved, invariant
        super().__init__(self.render())

    def render(self) -> str:
        at = f" at particle {self.particle}" if self.particle is not None else ""
        if self.invariant:
            what = f"invariant '{self.field}' failed{at}"
        else:
            what = f"'{self.field}'{at} became NaN or infinite"
        when = []
        if self.step is not None:
            when.append(f"step {self.step}")
        if self.time is not None:
            when.append(f"t = {self.time:.6g}")
        text = f"Divergence: {what}" + (f" ({', '.join(when)})" if when else "")
        if self.detail:
            text += f"\n  {self.detail}"
        if self.saved:
            text += f"\n  frames written so far are kept; the last good state is in {self.saved}"
            text += (
                "\n  fix the scene (a smaller dt, a stabilising term) and continue with --resume"
            )
        return text
