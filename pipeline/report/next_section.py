"""What ``eer report --next DIR`` shows of ``eer next``: the chosen runs and the targets.

Reads only ``DIR/next.json`` (written by ``eer next``), never simulates and imports no
model code. The plain structure returned here becomes the report's tables.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.report.tables import Table

#: header of each factor of a chosen point
HEADERS = {"supply_pressure_bar": "p_s [bar]", "critical_pressure_bar": "p_b [bar]",
           "tank_volume_l": "V_t [L]", "load_mass_kg": "load [kg]"}


def next_section(next_dir: str | Path | None) -> dict | None:
    """The report's section of ``eer next``, or None when ``next_dir`` holds no next.json.

    Returns
    -------
    dict or None
        ``points`` (Table: order, point, the factors, gain [nats]), ``targets`` (Table:
        parameter, 95 % now, 95 % after the chosen points), ``why`` (text), ``notes``
        (the excluded parameters, the prediction's assumptions, where it is optimistic).
    """
    if not next_dir:
        return None
    path = Path(next_dir) / "next.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text("utf-8"))
        chosen = doc.get("chosen") or [{} for _ in doc["points"]]
        factors = list(HEADERS)
        points = Table(["#", "point", *(HEADERS[f] for f in factors), "gain [nats]"])
        for k, (p, c) in enumerate(zip(doc["points"], chosen, strict=True), 1):
            gain = c.get("gain_nats")
            points.add([str(k), str(c.get("point_id", "")), *(f"{p[f]:g}" for f in factors),
                        "" if gain is None else f"{gain:.3g}"])
        targets = Table(["parameter", "95 % now", "95 % after the chosen runs"])
        for name, v in doc["targets"].items():
            targets.add([name, "[{:.4g}, {:.4g}]".format(*v["ci95_now"]),
                         "[{:.4g}, {:.4g}]".format(*v["ci95_after"])])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return {"points": Table([]), "targets": Table([]), "why": "",
                "notes": [f"{path}: not a readable next.json ({exc})"]}
    notes = [f"Not targeted: {n}: {r}" for n, r in (doc.get("excluded") or {}).items()]
    notes += [f"Optimistic for {n}: {w}" for n, w in (doc.get("optimistic") or {}).items()]
    notes += list(doc.get("assumptions") or [])
    return {"points": points, "targets": targets, "why": str(doc.get("why", "")),
            "notes": notes}
