"""Recovered energy and efficiency of the EER rig (paper Eqs. 12-14), with uncertainty.

- :mod:`pipeline.energy.formulas`: the pure formulas (E_rec, E_stored, air power, E_W).
- :mod:`pipeline.energy.balance`: a run's nominal balance, cycle by cycle.
- :mod:`pipeline.energy.uncertainty`: sensor accuracies and their propagation.
- :mod:`pipeline.energy.run_tables`, :mod:`pipeline.energy.campaign`: the output tables.
- :mod:`pipeline.energy.paper`: the paper's Section 4-5 numbers beside ours.
- :mod:`pipeline.energy.figures`: Fig. 11 and Figs. 6/7 style figures.
"""

from pipeline.energy.campaign import campaign_energy
from pipeline.energy.run_tables import energy_of_run

__all__ = ["campaign_energy", "energy_of_run"]
