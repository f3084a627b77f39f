"""ripjax: a differentiable JAX simulator of the rotary inverted pendulum under pole placement.

Modules are named after the paper's steps: :mod:`~ripjax.params` (Table 1), :mod:`~ripjax.model`
(eqs. 4-8), :mod:`~ripjax.linearize` (eqs. 12-19), :mod:`~ripjax.place` (pole placement),
:mod:`~ripjax.closed_loop` (closed loop, RK4), :mod:`~ripjax.metrics` (MP, eq. 27),
:mod:`~ripjax.paper` (the paper's two sweeps), :mod:`~ripjax.viz` (figures), :mod:`~ripjax.cli`.

``import ripjax`` imports nothing heavy: the core names (``ripjax.simulate``, ``ripjax.place`` ...) import
their module, and with it JAX, on first use (about 1-3 s, JAX's own import); no matplotlib, no Bokeh;
JAX's configuration is left alone;
``ripjax.plots``, ``ripjax.animate``, ``ripjax.report`` (from :mod:`ripjax.viz`) and ``ripjax.viz``,
``ripjax.search``, ``ripjax.paper``, ``ripjax.identify``, ``ripjax.design`` are imported on first use.
"""

import sys as _sys
import types as _types
from importlib import import_module as _import_module
from typing import TYPE_CHECKING as _TYPE_CHECKING

from .errors import InputError as InputError
from .errors import PlacementError as PlacementError

if _TYPE_CHECKING:  # for type checkers and IDEs; at run time these are imported on first use (below)
    from .interop import closed_loop_statespace as closed_loop_statespace
    from .interop import lqr as lqr
    from .interop import to_statespace as to_statespace
    from .linearize import controllability_matrix as controllability_matrix
    from .linearize import controllability_rank as controllability_rank
    from .linearize import linearize as linearize
    from .linearize import open_loop_poles as open_loop_poles
    from .metrics import FAIL_ANGLE as FAIL_ANGLE
    from .metrics import FREEZE_ANGLE as FREEZE_ANGLE
    from .metrics import SettleTolerance as SettleTolerance
    from .metrics import max_pendulum_angle as max_pendulum_angle
    from .metrics import verdicts as verdicts
    from .model import dynamics as dynamics
    from .params import PAPER_PARAMS as PAPER_PARAMS
    from .params import Params as Params
    from .params import load_params as load_params
    from .place import C1 as C1
    from .place import C2 as C2
    from .place import characteristic_coefficients as characteristic_coefficients
    from .place import place as place
    from .poles import format_poles as format_poles
    from .poles import parse_poles as parse_poles
    from .sharding import use_all_cpu_cores as use_all_cpu_cores
    from .trajectory import Trajectory as Trajectory
    from .trajectory import simulate as simulate


_CORE = {
    "Trajectory": "ripjax.trajectory",
    "simulate": "ripjax.trajectory",
    "closed_loop_statespace": "ripjax.interop",
    "lqr": "ripjax.interop",
    "to_statespace": "ripjax.interop",
    "controllability_matrix": "ripjax.linearize",
    "controllability_rank": "ripjax.linearize",
    "linearize": "ripjax.linearize",
    "open_loop_poles": "ripjax.linearize",
    "FAIL_ANGLE": "ripjax.metrics",
    "FREEZE_ANGLE": "ripjax.metrics",
    "SettleTolerance": "ripjax.metrics",
    "max_pendulum_angle": "ripjax.metrics",
    "verdicts": "ripjax.metrics",
    "dynamics": "ripjax.model",
    "PAPER_PARAMS": "ripjax.params",
    "Params": "ripjax.params",
    "load_params": "ripjax.params",
    "C1": "ripjax.place",
    "C2": "ripjax.place",
    "characteristic_coefficients": "ripjax.place",
    "place": "ripjax.place",
    "format_poles": "ripjax.poles",
    "parse_poles": "ripjax.poles",
    "use_all_cpu_cores": "ripjax.sharding",
    "rig_measures": "ripjax.search.rig_measures",  # the search layer's robust measures, imported on first use
    "rig_sensitivity": "ripjax.search.rig_measures",
}
"""The core names ``import ripjax`` offers, each imported (with JAX) on first use: ``import ripjax``
itself costs no JAX import, so ``ripjax --help`` and one-line argument errors answer at once."""

_LAZY = {
    "plots": "ripjax.viz.plots",
    "animate": "ripjax.viz.animate",
    "report": "ripjax.viz.report",
    "viz": "ripjax.viz",
    "search": "ripjax.search",
    "paper": "ripjax.paper",
    "identify": "ripjax.identify",
    "design": "ripjax.design",
    "metrics": "ripjax.metrics",
    "closed_loop": "ripjax.closed_loop",
    "trajectory": "ripjax.trajectory",
    "sharding": "ripjax.sharding",
}


def __getattr__(name):  # PEP 562: the core names and the heavier layers are imported on first use
    if name == "__version__":
        globals()[name] = v = _import_module("ripjax._version").version()
        return v
    if name in _CORE:
        value = getattr(_import_module(_CORE[name]), name)
        globals()[name] = value
        return value
    if name in _LAZY:
        module = _import_module(_LAZY[name])
        globals()[name] = module
        return module
    raise AttributeError(f"module 'ripjax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_CORE) | set(_LAZY) | {"__version__"})


class _Package(_types.ModuleType):
    """Importing a submodule sets it as an attribute of the package; for ``ripjax.place`` and
    ``ripjax.linearize``, whose module and function share a name, the attribute stays the function
    (as when the names were imported eagerly)."""

    def __setattr__(self, name, value):
        if name in _CORE and isinstance(value, _types.ModuleType) and value.__name__ == _CORE[name]:
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
