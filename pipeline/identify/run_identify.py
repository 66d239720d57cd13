"""Library entry point of the identification: runs and a parameter set in, the document out."""

from __future__ import annotations

from pipeline.identify.friction_law import LAW_PARAMETERS
from pipeline.identify.identification import identify


def identify_campaign(runs, base, progress=None) -> dict:
    """:func:`identification.identify` with the model's constants taken from ``base``.

    Parameters
    ----------
    runs : list of Run
        The campaign.
    base : ParameterSet
        The model's parameter set (``kappa``, ``k_St``, the friction law's ``delta`` and
        ``u_e``, and the law's start values).
    progress : iterable or None
        A progress wrapper of ``runs``.
    """
    v = base.values()
    return identify(
        runs, float(v["kappa"]), float(v["k_St"]),
        {"delta": float(v["delta"]), "u_e": float(v["u_e"])},
        {n: float(v[n]) for n in LAW_PARAMETERS}, progress=progress,
    )
