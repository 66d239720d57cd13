"""The bench campaign: the fixed cross-validation split of the 3 x 3 x 4 factorial.

Used by ``eer fit`` and ``eer validate`` (``--holdout``); it needs run metadata only
(``RunMeta`` or anything with the ``eer.run`` factor attributes).

Default holdout: one run per (supply pressure, critical pressure) cell, 9 of 36,
with the tank volume chosen by a Latin-square-like rule::

    vt index = (3 * i_ps + i_pb) mod 4     (i_ps, i_pb = 0, 1, 2; vt = 2, 3, 4, 5 L)

    ps \\ pb   0.5   1.0   1.5
    5 bar      2 L   3 L   4 L
    6 bar      5 L   2 L   3 L
    7 bar      4 L   5 L   2 L

Every supply pressure and every critical pressure is held out three times, every tank
volume at least twice (2 L three times), and the fit keeps all levels of every factor.
Runs are matched by operating point (metadata), not by file name.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from pipeline.errors import ParameterError

SUPPLY_LEVELS_BAR = (5.0, 6.0, 7.0)
CRITICAL_LEVELS_BAR = (0.5, 1.0, 1.5)
TANK_LEVELS_L = (2.0, 3.0, 4.0, 5.0)


def default_holdout_points() -> list[tuple[float, float, float]]:
    """Return the held-out operating points ``(ps [bar gauge], pb [bar], vt [L])``."""
    points = []
    for i, ps in enumerate(SUPPLY_LEVELS_BAR):
        for j, pb in enumerate(CRITICAL_LEVELS_BAR):
            points.append((ps, pb, TANK_LEVELS_L[(3 * i + j) % len(TANK_LEVELS_L)]))
    return points


def _key(meta) -> tuple[float, float, float]:
    return (
        round(float(meta.supply_pressure_bar), 3),
        round(float(meta.critical_pressure_bar), 3),
        round(float(meta.tank_volume_l), 3),
    )


def _at_most_a_third(ids: list[str], n: int) -> list[str]:
    """``ids`` cut to at most n // 3 runs of an ``n``-run campaign, evenly spread over the
    sorted ids (a small campaign keeps two thirds of its runs for the fit)."""
    cap = n // 3
    if len(ids) <= cap:
        return ids
    if cap == 0:
        return []
    ids = sorted(ids)
    step = len(ids) / cap
    return [ids[int(k * step)] for k in range(cap)]


def select_holdout(metas: Sequence, spec: str | Iterable[str] | None) -> list[str]:
    """Return the run ids to hold out.

    Parameters
    ----------
    metas : sequence of RunMeta
        The campaign's runs.
    spec : str, iterable of str or None
        ``"default"`` (the split above, by operating point, at most a third of the
        runs: :func:`_at_most_a_third`), ``"none"``/None/empty
        (fit on everything), or run ids (a comma-separated string or a list).

    Raises
    ------
    ParameterError
        A named run id is not in the campaign.
    """
    if spec is None:
        return []
    if isinstance(spec, str):
        s = spec.strip()
        if s.lower() in ("", "none", "false"):
            return []
        if s.lower() == "default":
            wanted = {tuple(round(v, 3) for v in p) for p in default_holdout_points()}
            return _at_most_a_third([m.run_id for m in metas if _key(m) in wanted], len(metas))
        spec = [part.strip() for part in s.split(",") if part.strip()]
    ids = [str(r) for r in spec]
    known = {m.run_id for m in metas}
    missing = [r for r in ids if r not in known]
    if missing:
        raise ParameterError(
            f"holdout: run(s) {', '.join(missing)} not in the campaign "
            f"(known: {', '.join(sorted(known))})"
        )
    return ids
