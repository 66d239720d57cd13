"""The campaign a parameter set was fitted on: its runs' metadata (operating points, ambient).

``params.json`` lists the fit's runs (``runs.fit``); their metadata is in the
ingest's Parquet files (``<runs>/<run_id>.parquet``, key-value metadata
``eer.run`` / ``eer.rig``), read here without loading the tables. A parameter
file without a run list (a named set, a hand-made file) stands for the whole
folder.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import schema
from pipeline.errors import InputError
from pipeline.fit_record import fit_record

log = logging.getLogger(__name__)

#: operating-point factors a design can vary, in bench units (the ``eer.run`` keys)
FACTORS = schema.FACTORS
#: factors of the issue's SPEC and of recommendation.json's "point"
SETTINGS = schema.CAMPAIGN_FACTORS


@dataclass(frozen=True)
class Campaign:
    """The recovery runs a parameter set was fitted on.

    Attributes
    ----------
    metas : tuple of RunMeta
        Their metadata (bench units: bar gauge, L, kg; ambient [Pa abs], [K]).
    source : str
        Where they were read from (for messages).
    """

    metas: tuple
    source: str

    def values(self, factor: str) -> np.ndarray:
        """Distinct values of ``factor`` in the campaign, increasing [its unit]."""
        return np.unique([float(getattr(m, factor)) for m in self.metas])

    def span(self, factor: str) -> tuple[float, float]:
        """Smallest and largest value of ``factor`` the model was fitted on [its unit]."""
        v = self.values(factor)
        return float(v[0]), float(v[-1])

    def base(self) -> dict:
        """What a design point takes from the campaign: ambient, load, geometry, rig.

        The median over the runs (the sample campaign has one value of each);
        ``load_mass_kg`` is the default of a design that does not vary it.
        """
        out = {}
        for key in (
            "ambient_pressure_pa",
            "ambient_temperature_k",
            "load_mass_kg",
            "bore_mm",
            "rod_mm",
            "stroke_mm",
        ):
            out[key] = float(np.median([float(getattr(m, key)) for m in self.metas]))
        out["rig"] = str(self.metas[0].rig)
        return out


def read_meta(path: Path):
    """The ``RunMeta`` of an ingested run table, from its Parquet metadata only."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.ingest.meta import MetaError, parse_meta

    try:
        kv = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(path, f"not a readable Parquet run table ({exc})") from None
    if b"eer.run" not in kv:
        raise InputError(path, "Parquet file has no eer.run metadata (not written by eer ingest)")
    try:
        meta, _ = parse_meta(json.loads(kv[b"eer.run"]), json.loads(kv.get(b"eer.rig", b"{}")))
    except MetaError as exc:
        raise InputError(path, str(exc)) from None
    return meta


def fit_campaign(record, runs_dir: str | Path, params_path: str = "") -> Campaign:
    """The recovery runs ``record`` (a params.json document) was fitted on.

    Parameters
    ----------
    record : FitRecord or dict
        The parameter file (:mod:`pipeline.fit_record`, or its JSON); ``runs_fit``
        lists the run ids.
    runs_dir : str or Path
        Folder of the ingest's ``<run_id>.parquet`` files.
    params_path : str
        The parameter file's name, for messages.

    Raises
    ------
    InputError
        The folder is missing or holds none of the fit's runs.
    """
    folder = Path(runs_dir)
    if not folder.is_dir():
        raise InputError(folder, "runs folder not found (run `eer ingest` first, or give --runs)")
    if isinstance(record, dict):
        record = fit_record(record, params_path or "params.json")
    ids = list(record.runs_fit)
    if ids:
        files = [folder / f"{rid}.parquet" for rid in ids]
        missing = [f.stem for f in files if not f.exists()]
        if len(missing) == len(files):
            raise InputError(
                folder,
                f"holds none of the {len(ids)} runs {params_path or 'the fit'} was fitted on",
            )
        if missing:
            log.warning(
                "eer design: %s: %d fit run(s) missing (%s%s): ranges from the others",
                folder,
                len(missing),
                ", ".join(missing[:3]),
                " ..." if len(missing) > 3 else "",
            )
        files = [f for f in files if f.exists()]
    else:
        files = sorted(folder.glob("*.parquet"))
        if not files:
            raise InputError(folder, "no run table (.parquet) found")
    metas = tuple(m for m in (read_meta(f) for f in files) if m.recovery)
    if not metas:
        raise InputError(folder, "none of the fit's runs is a recovery run")
    return Campaign(metas=metas, source=str(folder))
