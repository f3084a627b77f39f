"""The pole search: the design space, the problems, one search driver and the searches built on it.

The public face (each name imported on first use): the design space
(:class:`~ripjax.search.space.DesignBox`, ``theta`` <-> poles), the states
(:class:`~ripjax.search.problem.RegionBox`, :func:`~ripjax.search.problem.sobol_states`) and measures of a
result (:func:`~ripjax.search.measures.controller_measures`, the report's;
:func:`~ripjax.search.rig_measures.rig_measures` on sampled plants), the driver
(:func:`~ripjax.search.driver.run_gradient`, :func:`~ripjax.search.driver.run_zeroth_order`,
:class:`~ripjax.search.driver.SearchState`), the searches (:func:`~ripjax.search.gradient.run_search` on
the ideal loop, :func:`~ripjax.search.hybrid.run_hybrid` (the default: gradient first, CMA-ES to finish),
:func:`~ripjax.search.population.run_population`, :class:`~ripjax.search.boundary.BoundaryProblem` (the
boundary-integral gradient of the hard caught fraction), :func:`~ripjax.search.baselines.run_baseline`,
:func:`~ripjax.search.robust.run_robust_gradient`
and :func:`~ripjax.search.robust.run_robust_cmaes` on the rig) and the objective's pieces the benchmarks
time (:func:`~ripjax.search.gradient.make_value_and_grad`, :func:`~ripjax.search.surrogate.surrogate_batch`).
Anything else is imported from its module.
"""

from .._lazy import face as _face

_NAMES = {
    **dict.fromkeys(["DesignBox", "DEFAULT_BOX", "poles_to_theta", "theta_to_poles", "theta_to_coefficients"],
                    "space"),
    **dict.fromkeys(["RegionBox", "DEFAULT_REGION", "sobol_states", "measures", "axis_reaches"], "problem"),
    **dict.fromkeys(["SurrogateConfig", "surrogate_batch", "soft_outcome"], "surrogate"),
    **dict.fromkeys(["SearchState", "Step", "run_gradient", "ZerothState", "RandomSampler", "CMASampler",
                     "run_zeroth_order"], "driver"),
    **dict.fromkeys(["SearchSettings", "IdealProblem", "run_search", "checkpoint_path", "initial_theta",
                     "gain_from_theta", "make_value_and_grad", "robust_mean_gradient", "hard_scores"], "gradient"),
    **dict.fromkeys(["run_baseline", "METHODS"], "baselines"),
    **dict.fromkeys(["PopulationConfig", "PopulationProblem", "prune_members", "run_population", "run_members"],
                    "population"),
    **dict.fromkeys(["HybridConfig", "run_hybrid"], "hybrid"),
    **dict.fromkeys(["BoundaryGradient", "BoundaryProblem", "boundary_gradient", "boundary_estimate"], "boundary"),
    **dict.fromkeys(["PlantAggregate", "DEFAULT_AGGREGATE", "RigProblem", "make_rig_value_and_grad",
                     "rig_caught_per_plant", "run_robust_gradient", "run_robust_cmaes"], "robust"),
    **dict.fromkeys(["verify_boundary", "numpy_rk4_outcomes"], "verify"),
    **dict.fromkeys(["controller_measures", "plane_categories"], "measures"),
    **dict.fromkeys(["rig_measures", "rig_sensitivity"], "rig_measures"),
    **dict.fromkeys(["write_json_atomic"], "checkpoint"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = _face(__name__, _NAMES)
