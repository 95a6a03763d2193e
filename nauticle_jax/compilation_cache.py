"""JAX's persistent compilation cache, switched on for the ``nauticle`` command line.

Loading a scene compiles a few dozen small programs (neighbour-list sizing, initial values)
and running it compiles the frame; on 2 CPU cores that is several seconds per command, the
same seconds every time. With the persistent cache a second ``nauticle check``, ``plan`` or
``run`` of a scene (or of one that differs only in constants that are parameters) reads the
compiled programs from disk instead.

Where (the setting a user changes, documented in the README):

* ``NAUTICLE_JAX_CACHE=<dir>``: that directory;
* ``NAUTICLE_JAX_CACHE=off`` (or ``0``, ``no``, ``false``, empty): no persistent cache;
* unset: ``$XDG_CACHE_HOME/nauticle-jax/xla``, by default ``~/.cache/nauticle-jax/xla``.

The same directory keeps the SFL parser's tables (:data:`PARSER_FILE`), so that a fresh
process does not analyse the grammar again (~60 ms).

A cache directory the user gave JAX itself (``JAX_COMPILATION_CACHE_DIR`` or
``jax.config.update("jax_compilation_cache_dir", ...)``) is respected and left alone,
together with JAX's thresholds for what is worth caching. The library does not switch the
cache on by itself (importing it changes no global JAX setting); scripts call :func:`enable`
to get what the command line has.
"""

from __future__ import annotations

import os
from pathlib import Path

import sfl.parser

ENV = "NAUTICLE_JAX_CACHE"
PARSER_FILE = "sfl-grammar.lark.pickle"
"""The file in the cache directory that holds the SFL parser's tables (sfl.parser.use_cache);
not named ``*-cache``, which JAX takes for its own entries."""
_OFF = {"", "0", "off", "no", "false", "none"}


def cache_dir(environ=None) -> Path | None:
    """The directory :func:`enable` would use, from ``NAUTICLE_JAX_CACHE`` (None: off)."""
    env = os.environ if environ is None else environ
    value = env.get(ENV)
    if value is not None:
        if value.strip().lower() in _OFF:
            return None
        return Path(value).expanduser()
    base = env.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "nauticle-jax" / "xla"


def enable(path: str | os.PathLike | None = None) -> Path | None:
    """Switch on JAX's persistent compilation cache for every program of this process.

    Args:
        path: the cache directory; ``None`` takes :func:`cache_dir` (the environment).

    Returns:
        The directory in use (JAX's own setting where the user made one), or ``None`` when
        the cache is off or the directory cannot be created (then nothing changes: a
        read-only home must not stop a run).

    Every program is cached, however quick its compilation (JAX's default keeps only those
    over one second, which would leave out the many small programs of a scene's loading).
    Call it before the first compilation: JAX fixes its cache when it compiles the first
    program of the process. Where it switches JAX's cache on it also keeps the SFL parser's
    tables there (:func:`sfl.parser.use_cache`), before the first parse.
    """
    import jax

    own = getattr(jax.config, "jax_compilation_cache_dir")  # noqa: B009 (not in the stubs)
    if own:
        return Path(own)
    target = Path(path).expanduser() if path is not None else cache_dir()
    if target is None:
        return None
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(target))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    sfl.parser.use_cache(target / PARSER_FILE)
    return target
