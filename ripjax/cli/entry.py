"""JAX's configuration for the entry points (the ``ripjax`` command, the designer): devices, precision and
the persistent compilation cache.  The library never changes JAX's configuration; only the entry points
call :func:`configure_entry_point`, which does so on purpose (issue 19: JAX configuration out of core)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError

__all__ = ["compile_cache_dir", "configure_entry_point", "cpu_devices"]


def compile_cache_dir() -> Path | None:
    """Where entry points keep compiled kernels between runs: ``$RIPJAX_CACHE_DIR`` (``off`` for none),
    else ``$XDG_CACHE_HOME/ripjax/jax`` or ``~/.cache/ripjax/jax``."""
    env = os.environ.get("RIPJAX_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "none", "0") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "ripjax" / "jax"


def cpu_devices() -> int | None:
    """How many JAX CPU devices the entry points make: ``$RIPJAX_CPU_DEVICES`` (a positive whole number:
    ``1`` keeps the process on one device, as a Python session that never calls
    :func:`~ripjax.sharding.use_all_cpu_cores` is), else ``None``: one per core.

    Raises:
        InputError: the variable is set to anything but a positive whole number.
    """
    env = os.environ.get("RIPJAX_CPU_DEVICES")
    if env is None or not env.strip():
        return None
    try:
        n = int(env.strip())
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"RIPJAX_CPU_DEVICES must be a positive whole number of CPU devices, got {env[:40]!r}")
    return n


def configure_entry_point(*, float64: bool) -> None:
    """For entry points (the ``ripjax`` command, the designer), never the library: one CPU device per core
    (:func:`ripjax.sharding.use_all_cpu_cores`; :func:`cpu_devices` of them if ``$RIPJAX_CPU_DEVICES`` is
    set; kept as they are if JAX is already running in this process),
    the precision, and the persistent compilation cache of :func:`compile_cache_dir` (about 13 % of a short
    run's time, docs/cli.md).  Changes JAX's global configuration, on purpose."""
    import jax  # here, not at the top: the command checks its input (and $RIPJAX_CPU_DEVICES) without JAX

    from ..sharding import use_all_cpu_cores

    try:
        use_all_cpu_cores(cpu_devices())
    except RuntimeError:  # JAX already running (called in-process): keep its devices
        pass
    jax.config.update("jax_enable_x64", bool(float64))
    cache = compile_cache_dir()
    if cache is not None:
        try:
            jax.config.update("jax_compilation_cache_dir", str(cache))
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        except (AttributeError, ValueError):  # pragma: no cover - a JAX without the persistent cache
            pass
