"""What importing ripjax does, in one fresh interpreter (one import-lightness probe instead of one
interpreter per claim): JAX's configuration untouched, no plotting or upper layer loaded by ``import
ripjax``, the paper layer without figures, viz without a backend choice, the designer without Bokeh, the
lazy layers, ``use_all_cpu_cores`` too late, and the designer without its extra.

The probe runs its checks in an order in which each one still sees a clean interpreter for what it
checks (nothing a later step imports is needed by an earlier one); every result is one JSON line."""

import json
import subprocess
import sys

import pytest

PROBE = r"""
import json, sys
out = {}

# 1. import ripjax: JAX's configuration unchanged, nothing heavy, no upper layer
import jax
names = ("jax_enable_x64", "jax_platforms", "jax_default_matmul_precision", "jax_num_cpu_devices",
         "jax_compilation_cache_dir", "jax_debug_nans", "jax_default_device")
before = {n: repr(getattr(jax.config, n, None)) for n in names}
import ripjax
after = {n: repr(getattr(jax.config, n, None)) for n in names}
out["config"] = {"before": before, "after": after}
out["heavy"] = sorted(m for m in sys.modules if m.split(".")[0] in ("matplotlib", "bokeh", "tqdm", "optax", "cma"))
out["layers"] = sorted(m for m in sys.modules if m.split(".")[:2] in (["ripjax", "viz"], ["ripjax", "cli"],
                                                                    ["ripjax", "design"], ["ripjax", "search"],
                                                                    ["ripjax", "paper"]))

# 2. the paper layer computes without figures
import ripjax.paper.reproduce, ripjax.paper.experiments
out["paper_imports"] = sorted(m for m in sys.modules if m.startswith("ripjax.viz") or m.startswith("matplotlib"))

# 3. the CLI's parser without Bokeh
import ripjax.cli
ripjax.cli.build_parser()
out["cli_bokeh"] = "bokeh" in sys.modules

# 4. the designer's package: no Bokeh, no pyplot, JAX's configuration unchanged
cfg = (jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices)
import ripjax.design, ripjax.design.engine
out["design"] = {"bokeh": "bokeh" in sys.modules, "pyplot": "matplotlib.pyplot" in sys.modules,
                 "config_same": (jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices) == cfg}

# 5. viz chooses no backend and imports no pyplot
import matplotlib
matplotlib.use("pdf")
import ripjax.viz.plots, ripjax.viz.animate, ripjax.viz.report, ripjax.viz.paper_figures, ripjax.viz.search_figures
out["viz"] = {"backend": matplotlib.get_backend(), "pyplot": "matplotlib.pyplot" in sys.modules}

# 6. the lazy layers of the package face
lazy = {}
for name in ("plots", "animate", "report", "viz", "search", "paper", "design", "metrics", "closed_loop", "sharding"):
    lazy[name] = getattr(ripjax, name).__name__
from ripjax import plots
out["lazy"] = {"names": lazy,
               "same": plots is sys.modules["ripjax.viz.plots"] and ripjax.animate is sys.modules["ripjax.viz.animate"],
               "has_functions": callable(ripjax.plots.plot_region_map) and callable(ripjax.animate.animate)}

# 7. use_all_cpu_cores once the backends are up: one clear line
import jax.numpy as jnp
jnp.zeros(1).block_until_ready()
try:
    ripjax.use_all_cpu_cores(2)
    out["too_late"] = None
except RuntimeError as exc:
    out["too_late"] = str(exc)

# 8. the designer without its extra says how to install it (last: it hides Bokeh from this interpreter)
import contextlib, io
sys.modules["bokeh"] = None
err = io.StringIO()
with contextlib.redirect_stderr(err):
    code = ripjax.design.main(["--no-browser"])
out["no_extra"] = {"code": code, "stderr": err.getvalue().strip(), "hint": ripjax.design.INSTALL_HINT}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def probe():
    res = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=180,
                         env={**__import__("os").environ, "PYTHONWARNINGS": "ignore"})
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_import_ripjax_leaves_jax_config_alone(probe):
    assert probe["config"]["after"] == probe["config"]["before"]
    assert probe["config"]["after"]["jax_enable_x64"] == "False"


def test_import_ripjax_imports_no_plotting_and_no_upper_layer(probe):
    assert probe["heavy"] == []
    assert probe["layers"] == []


def test_the_paper_layer_imports_no_figures(probe):
    assert probe["paper_imports"] == []


def test_importing_the_cli_does_not_import_bokeh(probe):
    assert probe["cli_bokeh"] is False


def test_importing_the_designer_changes_no_global_state(probe):
    assert probe["design"] == {"bokeh": False, "pyplot": False, "config_same": True}


def test_importing_viz_chooses_no_backend_and_no_pyplot(probe):
    assert probe["viz"] == {"backend": "pdf", "pyplot": False}


def test_layers_load_on_first_use_after_a_plain_import(probe):
    assert probe["lazy"]["same"] and probe["lazy"]["has_functions"]
    assert probe["lazy"]["names"] == {"plots": "ripjax.viz.plots", "animate": "ripjax.viz.animate",
                                      "report": "ripjax.viz.report", "viz": "ripjax.viz", "search": "ripjax.search",
                                      "paper": "ripjax.paper", "design": "ripjax.design", "metrics": "ripjax.metrics",
                                      "closed_loop": "ripjax.closed_loop", "sharding": "ripjax.sharding"}


def test_use_all_cpu_cores_too_late_is_one_clear_line(probe):
    line = probe["too_late"]
    assert line is not None and "\n" not in line
    assert line.startswith("use_all_cpu_cores() must run before JAX initialises its backends")


def test_without_the_design_extra_it_says_how_to_install_it(probe):
    r = probe["no_extra"]
    assert r["code"] == 2 and r["stderr"] == r["hint"] and 'pip install "ripjax[design]"' in r["hint"]
