"""Recovered energy and efficiency of the EER rig (paper Eqs. 12-14), with uncertainty.

- :mod:`pipeline.energy.formulas`: the pure formulas (E_rec, E_stored, air power, E_W).
- :mod:`pipeline.energy.balance`: a run's nominal balance, cycle by cycle.
- :mod:`pipeline.energy.uncertainty`: sensor accuracies and their propagation.
- :mod:`pipeline.energy.run_tables`, :mod:`pipeline.energy.campaign`: the output tables.
- :mod:`pipeline.energy.paper`: the paper's Section 4-5 numbers beside ours.
- :mod:`pipeline.energy.figures`: Fig. 11 and Figs. 6/7 style figures.
"""

from pipeline.lazy import exports

#: public names -> their modules, imported on first use (pipeline.lazy): the light
#: modules of this package (an eer command's options) load without numpy
_LAZY = {
    "campaign_energy": "pipeline.energy.campaign",
    "energy_of_run": "pipeline.energy.run_tables",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = exports(__name__, _LAZY)
