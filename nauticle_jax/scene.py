"""The Python API: :func:`load` a scene file into a :class:`Scene` you can step, run or transform.

>>> scene = load("cases/exponential_decay.yaml")              # doctest: +SKIP
>>> state = scene.step(scene.params, scene.state)             # one pure step
>>> result = scene.run("out")                                 # frames, VTK, HDF5
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from operators import default_registry
from sfl import SFLError, parse
from sfl.errors import did_you_mean
from sfl.evaluator import evaluate_expression
from sfl.registry import Registry

from . import auxiliary
from .case import Case, Definition, InitialCondition, Located, Text, load_case
from .errors import CaseError
from .output import read_h5_frame, read_vtk
from .plan import Plan, Setup, make_plan
from .program import Program
from .runner import FrameInfo, Runner, RunResult
from .state import State

PRECISIONS = {"single": "float32", "double": "float64"}


def set_precision(precision: str) -> str:
    """The dtype name for ``"single"``/``"double"``.

    JAX's 64-bit mode is switched on in both cases: host-side values (particle counts, step
    counts, output times) are always computed in float64, and a single-precision scene uses
    explicit float32 arrays throughout.
    """
    if precision not in PRECISIONS:
        raise CaseError(f"precision must be 'single' or 'double', not {precision!r}")
    if not jax.config.read("jax_enable_x64"):
        jax.config.update("jax_enable_x64", True)
    return PRECISIONS[precision]


def _override_text(name: str, value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, float, np.number)):
        return repr(float(value))
    if isinstance(value, str):
        return value
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        return "|".join(repr(float(x)) for x in arr)
    if arr.ndim == 2:
        return "|".join(";".join(repr(float(x)) for x in row) for row in arr)
    raise CaseError(f"--set {name}: cannot use a value of shape {arr.shape}")


def apply_overrides(case: Case, overrides: dict[str, Any] | None) -> Case:
    """The case with constants, variables or parameter_space entries replaced (``--set``)."""
    if not overrides:
        return case
    constants, variables, params = list(case.constants), list(case.variables), dict(case.parameters)
    names = [c.name for c in constants] + [v.name for v in variables] + list(params)
    for name, value in overrides.items():
        text = _override_text(name, value)
        at = Located("--set", None, f"{name}={text}")
        try:
            new = Text(parse(text), at)
        except SFLError as err:
            raise err.located(f"--set {name}") from None
        for group in (constants, variables):
            for i, d in enumerate(group):
                if d.name == name:
                    group[i] = Definition(name, new, d.at)
                    break
            else:
                continue
            break
        else:
            if name in params:
                params[name] = new
            elif name == "dt":
                variables.insert(0, Definition("dt", new, at))
            elif any(f.name == name for f in case.fields):
                raise CaseError(
                    f"--set {name}: '{name}' is a field; --set changes only "
                    "constants, variables and parameter_space entries",
                    hint=f"valid names: {', '.join(names)}",
                )
            else:
                raise CaseError(
                    f"--set {name}: no constant, variable or parameter_space entry "
                    f"is called '{name}'{did_you_mean(name, names)}",
                    hint=f"valid names: {', '.join(names)}",
                )
    return replace(case, constants=tuple(constants), variables=tuple(variables), parameters=params)


def _hot_start(
    case: Case, ic: InitialCondition, plan: Plan, setup: Setup
) -> tuple[Plan, Setup, dict, float, list]:
    """Particle values (and, from HDF5, variables and time) from ``initial_condition`` ``ic``."""
    notes = []
    dim = plan.dim
    if dim is None:
        raise ic.at.error("a hot start needs a particle_system with a domain")
    if ic.file.suffix.lower() == ".vtk":
        data = read_vtk(ic.file, dim)
        variables, t0 = {}, 0.0
        notes.append(
            "hot start from VTK: particle fields restored; variables start from the "
            "scene's values and time from 0 (use an .h5 file to restore them too)"
        )
    else:
        frame = read_h5_frame(ic.file, ic.frame)
        data, variables, t0 = frame["fields"], frame["variables"], frame["time"]
    if "r" not in data:
        raise ic.at.error(f"'{ic.file.name}' holds no particle positions 'r'")
    r = np.asarray(data["r"], dtype=np.float64).reshape(len(data["r"]), -1)
    if r.shape[1] != dim:
        raise ic.at.error(f"'{ic.file.name}' holds {r.shape[1]}-D positions; the scene is {dim}-D")
    values = {"r": r}
    for f in plan.fields:
        if f.name in data:
            values[f.name] = np.asarray(data[f.name])
        else:
            notes.append(
                f"hot start: '{f.name}' is not in the file; it starts from its scene value"
            )
    for name, v in variables.items():
        if plan.variable(name) is not None:
            values[name] = np.asarray(v)
    gid = np.asarray(data.get("gid", np.zeros(len(r))))
    if case.grids:
        notes.append("hot start: the grid blocks are not used (particles come from the file)")
    capacity = max(plan.capacity - plan.n + len(r), len(r)) if plan.population else len(r)
    plan = replace(plan, n=len(r), capacity=capacity, notes=plan.notes + tuple(notes))
    setup.positions, setup.gid = values["r"], gid
    return plan, setup, values, t0, notes


class Scene:
    """A loaded scene: its Case, Plan, compiled Program, initial ``params`` and ``state``.

    ``params`` holds the scene's non-static constants as array leaves: change, sweep (vmap)
    or differentiate them. ``step(params, state)`` is pure and jittable.
    """

    def __init__(
        self,
        case: Case,
        precision: str = "double",
        registry: Registry | None = None,
        interactions_factory=None,
        capacity: int | None = None,
        search_radius: float | None = None,
        search_start: tuple | None = None,
    ):
        self.case = case
        self.precision = precision
        self.registry = registry or default_registry()
        self._factory = interactions_factory
        self._capacity = capacity
        self.search_radius = search_radius  # a merger's partner search radius, if set here
        self._search_scenes: dict[tuple, Scene] = {}  # with_search_radius's, kept for reruns
        dtype = set_precision(precision)
        plan, setup = make_plan(case, self.registry, dtype, capacity)
        initial_values: dict[str, np.ndarray] = {}
        t0 = 0.0
        if case.initial_condition is not None:
            plan, setup, initial_values, t0, _ = _hot_start(
                case, case.initial_condition, plan, setup
            )
        if interactions_factory is None and plan.needs_neighbours:
            import functools

            from .interactions import Interactions

            interactions_factory = functools.partial(
                Interactions.for_scene, search_radius=search_radius, start=search_start
            )
        self.setup = setup
        self.program = Program(plan, setup, self.registry, initial_values, interactions_factory)
        self.plan = self.program.plan
        self.params: dict[str, jax.Array] = self.program.default_params()
        self.frame_runners: dict = {}  # compiled frame programs, reused by every run
        inter = self.program.interactions
        time0 = jnp.asarray(t0, self.program.dtype)
        self._state: State | None = None
        if search_start is not None and inter is not None:
            # a scene a run switches to (with_search_radius): its own first state is only a
            # template for shapes, with the list of the run's particles, not of the grids
            # (which may be far denser than the particles left)
            state = self.program.init(self.params, neighbours=inter.initial_list())
            self._state = state.replace(time=time0)
        elif inter is not None:  # the list is allocated when the state is first asked for
            state = self.program.init(self.params, neighbours=inter.placeholder_list())
        else:
            state = self.program.init(self.params)
            self._state = state.replace(time=time0)
        self._probe = state.replace(time=time0)
        if self.plan.run_condition is not None:
            self._check_run_condition()
        for inv in self.plan.invariants:
            self._check_invariant(inv)
        auxiliary.check_scripts(self)

    @property
    def state(self) -> State:
        """The initial state. Its neighbour list is allocated (on the host, from the initial
        positions) when this is first read, so that checking or describing a scene does not
        pay for it."""
        if self._state is None:
            bare = self._probe.replace(neighbours=None, pairs={})
            self._state = self.program.with_neighbours(self.params, bare)
        return self._state

    @state.setter
    def state(self, value: State) -> None:
        """Replace the initial state (e.g. one with a bigger neighbour list), for runs."""
        self._state = value

    @property
    def probe_state(self) -> State:
        """The initial state with a placeholder neighbour list (one empty column): for
        abstract traces (``jax.eval_shape``) and for reading initial fields and variables,
        never for stepping. No host allocation."""
        return self._probe

    def _check_run_condition(self) -> None:
        """``run_simulation`` read during the run: its symbols and shape, checked abstractly."""
        shape = jax.eval_shape(
            lambda s: self.evaluate_global(self.plan.run_condition, s), self.probe_state
        ).shape
        if shape != ():
            n = self.plan.n
            what = (
                "a value per particle" if n and shape[:1] == (n,) else f"a value of shape {shape}"
            )
            raise self.case.parameters["run_simulation"].at.error(
                f"run_simulation must be one value (true or false), but this gives {what}",
                hint="reduce it over the particles with fmin, fmax, fsum or fmean",
            )

    def _check_invariant(self, inv) -> None:
        """An ``invariant`` condition: one value, or one scalar per particle (abstractly)."""
        shape = jax.eval_shape(
            lambda s: self.evaluate_global(inv.condition, s, where=inv.where), self.probe_state
        ).shape
        r = self.probe_state.fields.get("r")
        slots = r.shape[0] if r is not None else None
        if shape == () or (slots is not None and shape in ((slots,), (slots, 1))):
            return
        decl = next(d for d in self.case.invariants if d.name == inv.name)
        raise decl.condition.at.error(
            f"an invariant is true or false, for the scene or per particle; this gives a value "
            f"of shape {shape}",
            hint="compare with lt, gt, lte, gte, eq or reduce with fmin, fmax, fsum",
        )

    def with_capacity(self, capacity: int) -> Scene:
        """The same scene with ``capacity`` particle slots (compiled anew)."""
        return Scene(
            self.case, self.precision, self.registry, self._factory, capacity, self.search_radius
        )

    def with_search_radius(self, radius: float, state: State | None = None) -> Scene:
        """The same scene with its neighbour list built for a merger partner search radius
        ``radius`` (compiled anew, the particle slots kept; cached, so that runs again reuse
        the programs). ``state``: the run's state, whose particles size the first list."""
        capacity = self.plan.capacity if self.plan.population else self._capacity
        key = (capacity, radius)
        if key not in self._search_scenes:
            start = None
            if state is not None and state.alive is not None:
                r = np.asarray(state.fields["r"]).reshape(len(state.alive), -1)
                start = (r, np.asarray(state.alive))
            scene = Scene(
                self.case,
                self.precision,
                self.registry,
                self._factory,
                capacity,
                radius,
                start,
            )
            scene._search_scenes = self._search_scenes  # one cache for the family
            self._search_scenes[key] = scene
        return self._search_scenes[key]

    @property
    def interaction_radius(self) -> float | None:
        """The radius the neighbour list is built for (None without one)."""
        inter = self.program.interactions
        return None if inter is None else float(inter.radius)

    # --- pure functions ---------------------------------------------------------------------
    def step(self, params: dict[str, Any], state: State) -> State:
        """One time step with the state's ``dt``: a pure function of (params, state)."""
        return self.program.step(params, state)

    def init(self, params: dict[str, Any] | None = None) -> State:
        """The initial state for other ``params`` (initial values may depend on constants)."""
        return self.program.init(self.params if params is None else params)

    def fields(self, state: State, params: dict[str, Any] | None = None) -> dict[str, jax.Array]:
        """Every field of ``state`` (frozen ones recomputed from ``params``)."""
        return self.program.all_fields(self.params if params is None else params, state)

    def evaluate_global(self, expr, state: State, params=None, where: str | None = None):
        """Evaluate an SFL expression (text or parsed) to one value on ``state``.

        ``where`` names the text's origin in error messages (default: the scene's
        ``run_simulation`` entry when ``expr`` is the run condition).
        """
        if isinstance(expr, str):
            expr = parse(expr)
        if where is None and expr is self.plan.run_condition:
            where = self.case.parameters["run_simulation"].at.describe()
        params = self.params if params is None else params
        ctx = self.program.context(params, state)
        val = evaluate_expression(expr, ctx, where=where)
        return val.data

    # --- running ----------------------------------------------------------------------------
    def run(
        self,
        out_dir: str | Path | None = None,
        *,
        params: dict[str, Any] | None = None,
        resume: bool = False,
        vtk: bool = True,
        hdf5: bool = True,
        progress: Callable[[FrameInfo], None] | None = None,
        max_frames: int | None = None,
        allow_scripts: bool = False,
    ) -> RunResult:
        """Run to ``simulated_time``; with ``out_dir``, write VTK frames, ``scene.h5`` and series.

        Raises :class:`~nauticle_jax.errors.DivergenceError` if a value becomes NaN/Inf
        (frames written so far are kept and the checkpoint holds the last good state).
        A scene with ``script`` blocks runs only with ``allow_scripts`` (a
        :class:`~nauticle_jax.errors.CaseError` otherwise); each script runs after a frame is
        written where its condition holds, and once at the end
        (:class:`~nauticle_jax.auxiliary.ScriptRunner`).
        """
        scripts = None
        if self.case.scripts:
            if not allow_scripts:
                auxiliary.refuse_scripts(self.case)
            run_params = self.params if params is None else params
            scripts = auxiliary.ScriptRunner(self, run_params, Path(out_dir) if out_dir else None)
            user = progress

            def progress(info: FrameInfo) -> None:
                if user is not None:
                    user(info)
                scripts.after_frame(info.state, info.index)

        runner = Runner(self, out_dir, params, vtk=vtk, hdf5=hdf5, progress=progress)
        result = runner.run(resume=resume, max_frames=max_frames)
        if scripts is not None:  # once more at the end, as the original (write_case is 0)
            scripts.after_frame(result.state, None, write_case=0.0)
        return result

    def check(self) -> None:
        """Trace one step abstractly: every shape and symbol error surfaces, nothing runs."""
        from .frames import Recorder

        prog = self.program
        jax.eval_shape(lambda p, s: prog.step(p, s), self.params, self.probe_state)
        if self.plan.outputs:
            jax.eval_shape(
                lambda p, s: Recorder(prog)._values(p, s, prog.frozen(p), None),
                self.params,
                self.probe_state,
            )


def load(
    path: str | Path, overrides: dict[str, Any] | None = None, precision: str = "double"
) -> Scene:
    """Load, validate and compile a scene file.

    ``overrides`` replaces constants, variables or ``parameter_space`` entries, like
    ``nauticle run --set NAME=VALUE`` (values may be numbers, arrays or SFL text).
    ``precision`` is ``"double"`` (float64; switches on JAX x64) or ``"single"`` (float32).
    """
    case = load_case(path)
    case = apply_overrides(case, overrides)
    return Scene(case, precision)
