"""The paper's reproduction as data: the numbers it prints, its two sweeps and the claim records.

The public face (each name imported on first use): :func:`~ripjax.paper.reproduce.reproduce` and
:func:`~ripjax.paper.reproduce.compute_reproduction` (:class:`~ripjax.paper.reproduce.Reproduction`,
:class:`~ripjax.paper.reproduce.Claim`), :func:`~ripjax.paper.experiments.run_experiment` (the sweeps of
Figs. 11-14) and :func:`~ripjax.paper.experiments.paper_gains`.  Anything else is imported from its module.
"""

from .._lazy import face as _face

_NAMES = {
    **dict.fromkeys(["PAPER_ANGLES", "EXPERIMENT_AXIS", "paper_gains", "ExperimentResult", "run_experiment"],
                    "experiments"),
    **dict.fromkeys(["RESPONSE_STARTS", "Claim", "Reproduction", "paper_claims", "claims_markdown",
                     "compute_reproduction", "write_data", "reproduce"], "reproduce"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = _face(__name__, _NAMES)
