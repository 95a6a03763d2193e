"""Output: VTK frames for ParaView, one HDF5 file with every frame and a checkpoint, text series.

Layout of ``<out>/scene.h5``::

    attrs: scene_text, scene_file, nauticle_version, precision, constants (JSON),
           params (JSON), equations (JSON list of "name: lhs = rhs [if condition]")
    particles/id, particles/gid                  (N,)
    frames/time (F,), frames/step (F,), frames/index (F,)
    frames/fields/<name>    (F, N, *tshape)      every printable field, and r
    frames/variables/<name> (F, *tshape)
    frames/alive            (F, N)               with cutoff boundaries, sinks or emitters
    frames/fields/id, gid   (F, N)               with sinks or emitters: ids per frame (-1:
                                                 free slot); N grows if the run outgrew its
                                                 slots (earlier frames padded, not alive)
    checkpoint/...                               the whole state after the last frame

The checkpoint is rewritten after every frame, so a run that stops (divergence, Ctrl-C, a
crash) can be resumed from its last good frame with ``nauticle run --resume``.
VTK files (legacy, via meshio) hold the live particles with every printable field: scalars
as 1 component, vectors padded to 3, d x d tensors padded to 3 x 3 (9 components).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from .errors import CaseError, ResumeError

if TYPE_CHECKING:  # h5py and meshio are imported where used: a scene check never loads them
    import h5py

H5_NAME = "scene.h5"


def pad_vtk(value: np.ndarray, dim: int) -> np.ndarray:
    """(N, *tshape) -> (N,), (N, 3) or (N, 9) as ParaView expects."""
    n = value.shape[0]
    t = value.shape[1:]
    if t == ():
        return value
    if len(t) == 1:
        out = np.zeros((n, 3), value.dtype)
        out[:, : t[0]] = value
        return out
    out = np.zeros((n, 3, 3), value.dtype)
    out[:, : t[0], : t[1]] = value
    return out.reshape(n, 9)


def unpad_vtk(value: np.ndarray, dim: int) -> np.ndarray:
    """Inverse of :func:`pad_vtk` for a ``dim``-D scene (1 -> scalar, 3 -> vector, 9 -> d x d)."""
    if value.ndim == 1 or value.shape[1] == 1:
        return value.reshape(-1)
    if value.shape[1] == 3:
        return value[:, :dim] if dim > 1 else value[:, 0]
    if value.shape[1] == 9:
        return value.reshape(-1, 3, 3)[:, :dim, :dim]
    raise ValueError(
        f"a VTK array with {value.shape[1]} components is not a scalar, vector or tensor"
    )


def write_vtk(
    path: Path,
    positions: np.ndarray,
    fields: dict[str, np.ndarray],
    binary: bool,
    alive: np.ndarray | None = None,
    lines: tuple[np.ndarray, dict[str, np.ndarray]] | None = None,
) -> None:
    """One frame as a legacy VTK file of vertices with point data (live particles only).

    ``lines`` adds line cells (bonded pairs): ``(L, 2)`` slot indices of living particles
    and per-line cell data ``name -> (L,)`` (the vertices get 0 in those arrays).
    """
    import meshio

    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim == 1:
        pts = pts[:, None]
    compact = None
    if alive is not None:
        compact = np.cumsum(alive) - 1  # slot -> index among the living particles
        pts = pts[alive]
    n, dim = pts.shape
    pts3 = np.zeros((n, 3))
    pts3[:, :dim] = pts
    data = {}
    for name, v in fields.items():
        v = np.asarray(v, dtype=np.float64)
        if alive is not None:
            v = v[alive]
        data[name] = pad_vtk(v, dim)
    cells = [("vertex", np.arange(n, dtype=np.int64)[:, None])]
    cell_data = None
    if lines is not None:
        pairs, line_data = lines
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        cells.append(("line", pairs if compact is None else compact[pairs]))
        cell_data = {
            name: [np.zeros(n), np.asarray(values, np.float64)]
            for name, values in {"line_id": np.arange(len(pairs)), **line_data}.items()
        }
    mesh = meshio.Mesh(pts3, cells, point_data=data, cell_data=cell_data)
    # meshio prints "ASCII files are only meant for debugging" for every ASCII file; ASCII is
    # the original tool's default, so keep the console quiet. Legacy format 4.2 is read by
    # every ParaView since 5.0.
    with contextlib.redirect_stderr(io.StringIO()):
        meshio.write(str(path), mesh, file_format="vtk42", binary=binary)


def read_vtk(path: Path, dim: int) -> dict[str, np.ndarray]:
    """Particle data from a VTK file written by nauticle-jax: ``{"r": (N, d), field: ...}``."""
    import meshio

    try:
        mesh = meshio.read(str(path))
    except Exception as err:  # meshio raises many kinds
        raise CaseError(f"cannot read VTK file '{path}': {err}") from None
    out = {"r": np.asarray(mesh.points)[:, :dim] if dim > 1 else np.asarray(mesh.points)[:, 0]}
    for name, v in mesh.point_data.items():
        if name == "r":
            continue
        out[name] = unpad_vtk(np.asarray(v), dim)
    return out


class H5Store:
    """Appends frames to ``scene.h5`` and keeps the latest checkpoint."""

    def __init__(self, path: Path, mode: str = "w"):
        import h5py

        self.path = Path(path)
        self.file = h5py.File(self.path, mode)

    def close(self) -> None:
        """Flush and close the file."""
        if self.file:
            self.file.close()
            self.file = None

    def write_header(
        self, attrs: dict[str, Any], ids: np.ndarray | None, gid: np.ndarray | None
    ) -> None:
        """Scene metadata and constant particle arrays (once, at the start of a run)."""
        for k, v in attrs.items():
            self.file.attrs[k] = v
        if ids is not None:
            g = self.file.require_group("particles")
            g.create_dataset("id", data=ids)
            g.create_dataset("gid", data=gid)
        self.file.require_group("frames")
        self.file.flush()

    def _append(self, name: str, value: np.ndarray, slots: bool = False) -> None:
        """Append one frame's value; ``slots``: its first axis is the particle slots, which may
        grow during a run (earlier frames are then padded, their extra slots not alive)."""
        value = np.asarray(value)
        if name not in self.file:
            grow = (None,) if slots else value.shape[:1]
            self.file.create_dataset(
                name,
                data=value[None],
                maxshape=(None,) + grow + value.shape[1:],
                chunks=(1,) + value.shape if value.size else None,
            )
            return
        ds = self.file[name]
        if (
            slots
            and ds.maxshape[1] is None
            and value.shape[0] > ds.shape[1]
            and ds.shape[2:] == value.shape[1:]
        ):
            ds.resize(value.shape[0], axis=1)
        if ds.shape[1:] != value.shape:
            raise ResumeError(
                f"{self.path}: '{name}' has shape {ds.shape[1:]} in the file but {value.shape} now"
            )
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = value

    def append_frame(
        self,
        index: int,
        time: float,
        step: int,
        fields: dict[str, np.ndarray],
        variables: dict[str, np.ndarray],
        alive: np.ndarray | None,
    ) -> None:
        """Add one frame (all arrays on the host)."""
        self._append("frames/index", np.asarray(index))
        self._append("frames/time", np.asarray(time, dtype=np.float64))
        self._append("frames/step", np.asarray(step))
        for name, v in fields.items():
            self._append(f"frames/fields/{name}", v, slots=True)
        for name, v in variables.items():
            self._append(f"frames/variables/{name}", v)
        if alive is not None:
            self._append("frames/alive", alive, slots=True)

    def truncate_after(self, index: int) -> None:
        """Drop frames with index > ``index`` (a resumed run rewrites them)."""
        import h5py

        if "frames/index" not in self.file:
            return
        idx = self.file["frames/index"][...]
        keep = int(np.sum(idx <= index))

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.shape and obj.shape[0] == len(idx):
                obj.resize(keep, axis=0)

        self.file["frames"].visititems(visit)

    def save_checkpoint(self, payload: dict[str, Any]) -> None:
        """Replace the checkpoint group with ``payload`` (nested dicts of arrays/scalars)."""
        if "checkpoint" in self.file:
            del self.file["checkpoint"]
        g = self.file.create_group("checkpoint")
        _write_tree(g, payload)
        self.file.flush()


def _write_tree(group: h5py.Group, tree: dict[str, Any]) -> None:
    for k, v in tree.items():
        if isinstance(v, dict):
            _write_tree(group.create_group(k), v)
        elif v is None:
            continue
        elif isinstance(v, str):
            group.attrs[k] = v
        else:
            group.create_dataset(k, data=np.asarray(v))


def _read_tree(group: h5py.Group) -> dict[str, Any]:
    import h5py

    out: dict[str, Any] = dict(group.attrs)
    for k, v in group.items():
        out[k] = _read_tree(v) if isinstance(v, h5py.Group) else v[()]
    return out


def read_checkpoint(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The checkpoint payload and the file attributes of a ``scene.h5``."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if "checkpoint" not in f:
                raise ResumeError(f"{path} holds no checkpoint (the run wrote no frame)")
            return _read_tree(f["checkpoint"]), dict(f.attrs)
    except OSError as err:
        raise ResumeError(f"cannot read {path}: {err}") from None


def read_h5_frame(path: Path, frame: int | None) -> dict[str, Any]:
    """One stored frame: ``{"fields": {...}, "variables": {...}, "time": t, "index": k}``."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise CaseError(f"cannot read HDF5 file '{path}': {err}") from None
    with f:
        if "frames/time" not in f:
            raise CaseError(f"'{path}' holds no frames")
        count = f["frames/time"].shape[0]
        k = count - 1 if frame is None else frame
        if k < 0:
            k += count
        if not 0 <= k < count:
            raise CaseError(f"'{path}' holds frames 0..{count - 1}; frame {frame} does not exist")
        fields = {n: d[k] for n, d in f["frames/fields"].items()}
        if "frames/alive" in f:  # the particles living at that frame
            alive = np.asarray(f["frames/alive"][k], bool)
            fields = {n: v[alive] for n, v in fields.items()}
        out = {
            "fields": fields,
            "variables": {n: d[k] for n, d in f["frames/variables"].items()}
            if "frames/variables" in f
            else {},
            "time": float(f["frames/time"][k]),
            "index": int(f["frames/index"][k]),
        }
        return out


def key_to_array(key) -> np.ndarray | None:
    """A PRNG key as raw uint32 data (for the checkpoint)."""
    if key is None:
        return None
    return np.asarray(jax.random.key_data(key))


def key_from_array(data) -> jax.Array | None:
    """Inverse of :func:`key_to_array`."""
    if data is None:
        return None
    return jax.random.wrap_key_data(jnp.asarray(data, dtype=jnp.uint32))


class SeriesWriter:
    """The ``output:`` text files: one line ``time data...`` per recorded step."""

    def __init__(self, folder: Path, files: list[str], append: bool = False):
        self.paths = [Path(folder) / f for f in files]
        for p in self.paths:
            p.parent.mkdir(parents=True, exist_ok=True)
            if not append:
                p.write_text("")

    def write(self, records: list[np.ndarray]) -> None:
        """Append rows (one array of shape (rows, 1 + width) per output)."""
        for path, rows in zip(self.paths, records):
            if len(rows):
                with path.open("a") as fh:  # shortest text that reads back to the same float
                    fh.writelines(" ".join(repr(float(x)) for x in row) + "\n" for row in rows)


def scene_attrs(case, plan, setup, precision: str, version: str) -> dict[str, Any]:
    """The HDF5 attributes that describe a run's scene."""
    eqs = []
    for e in plan.equations:
        text = f"{e.name}: {e.lhs} = {e.rhs}"
        if e.condition is not None:
            text += f" [if {e.condition}]"
        eqs.append(text)
    consts = {k: np.asarray(v).tolist() for k, v in setup.constant_values.items()}
    return {
        "scene_text": case.text,
        "scene_file": str(case.file or ""),
        "nauticle_version": version,
        "precision": precision,
        "constants": json.dumps(consts),
        "params": json.dumps({k: np.asarray(v).tolist() for k, v in setup.params.items()}),
        "equations": json.dumps(eqs),
    }
