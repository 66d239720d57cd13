"""Recovery against a truth the fitted model does not know (no "inverse crime").

The synthetic campaign comes from a generator that is structurally different from the
model the fit uses:

* another friction law: Gaussian Stribeck drop (``delta`` = 2) and a wider sign
  smoothing (``u_tanh`` = 3 mm/s); the fit keeps ``delta`` = 1, ``u_tanh`` = 1 mm/s;
* pressure sensors with gains *and offsets* (+3 kPa on p_a, -2 kPa on p_b, +1 kPa on
  p_t) and a first-order lag of 1 ms; the fit knows gains only, and no lag;
* unequal valve delays: Val1 4 ms, Val2 12 ms, Val3 20 ms; the fit holds Val1's at the
  start set's 15 ms and Val3's at 15 ms, and fits Val2's;
* the bench's noise on every sensor, the measured boundary p_s included.

Four runs of the sample campaign (their logged valve events, first two cycles) at two
supply pressures and two tank volumes, so the subset check has two groups per split.

What is compared: only quantities that mean the same in both models. The wall heat
transfer coefficients (same geometry, so ``h S`` is the same conductance), the
effective areas, the gain of the p_a and p_b sensors and Val2's delay, and the friction
*force* at 0.05, 0.1 and 0.2 m/s (not ``f_s``/``f_c``: with another Stribeck law they are
other numbers). The assertion is the project's claim about a parameter: its ``ci95``
covers the generator's value, or the parameter is reported ``identified: false``.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from structural_rig import FIT_HOLDS, GAIN, TRUTH, sensed

from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.fitting import fit_campaign
from pipeline.calibrate.params_file import write_params

RUNS = ("ps5_pb1.0_vt2", "ps5_pb1.0_vt4", "ps7_pb1.0_vt2", "ps7_pb1.0_vt4")
FREE = {
    "h_a": {"min": 1.0, "max": 300.0, "log": True, "value": 25.0},
    "h_b": {"min": 1.0, "max": 300.0, "log": True, "value": 35.0},
    "h_t": {"min": 1.0, "max": 200.0, "log": True, "value": 22.0},
    "f_s": {"min": 10.0, "max": 500.0, "value": 110.0},
    "f_c": {"min": 5.0, "max": 400.0, "value": 90.0},
    "A_sa": {"min": 2e-6, "max": 3e-4, "log": True, "value": 4e-5},
    "A_ae": {"min": 2e-7, "max": 1e-4, "log": True, "value": 6e-6},
    "A_bo": {"min": 1e-6, "max": 3e-4, "log": True, "value": 4e-5},
    "d_v2": {"min": 0.0, "max": 0.05, "value": 0.015},
    "g_pa": {"min": -0.03, "max": 0.03, "value": 0.0},
    "g_pb": {"min": -0.03, "max": 0.03, "value": 0.0},
}
#: generator value of each compared parameter (same meaning in both models)
COMPARED = {
    "h_a": TRUTH["h_a"],
    "h_b": TRUTH["h_b"],
    "h_t": TRUTH["h_t"],
    "A_sa": TRUTH["A_sa"],
    "A_ae": TRUTH["A_ae"],
    "A_bo": TRUTH["A_bo"],
    "d_v2": TRUTH["d_v2"],
    "g_pa": GAIN["p_a"],
    "g_pb": GAIN["p_b"],
}
SPEEDS = (0.05, 0.1, 0.2)  # [m/s]
#: Floor on the compared parameters that are identified *and* cover the generator. A
#: trust stage that flags every parameter would pass the coverage check alone. Measured
#: on 2026-12-25 (b1fe965): 2 of 9, h_t and A_ae; the other seven are flagged, by the
#: weight-sensitivity check (A_sa, A_bo, d_v2, g_pa, g_pb: z 3.7-7.7), at a bound (h_a,
#: h_b) or by the subset spread (h_b). Three of those seven miss the generator's value
#: (A_sa, A_bo, d_v2), so the flags are earned.
IDENTIFIED_COVERING_MIN = 2


def _generator_runs(truth):
    """The structurally different generator (:mod:`structural_rig`): the model with the
    generator's friction law and delays, then the sensors' offsets, lag and noise
    applied to its outputs."""
    from conftest import replays_of

    rng = np.random.default_rng(20261218)
    return [
        SimpleNamespace(meta=meta, data=sensed(sim, float(meta.ambient_pressure_pa), rng))
        for meta, sim in replays_of(RUNS, truth, rtol=1e-9, atol=1e-9)
    ]


@pytest.fixture(scope="module")
def structural(tmp_path_factory):
    from pipeline.model import ParameterSet

    tmp = tmp_path_factory.mktemp("structural")
    truth = ParameterSet.named().with_values(TRUTH)
    start = ParameterSet.named().with_values({**TRUTH, **FIT_HOLDS})
    start_file = tmp / "start.json"
    start.save(start_file)
    cfg = load_fit_config(
        overrides={
            "start_set": str(start_file),
            "free": FREE,
            "signals": {
                "x": {"sigma": "sensor"},
                "p_a": {"sigma": "sensor"},
                "p_b": {"sigma": "sensor"},
                "p_t": {"sigma": "sensor"},
            },
            "decimate": 5,
            "multistart": {
                "n_starts": 4,
                "n_local": 1,
                "local_max_nfev": 6,
                "screen_runs": 2,
                "screen_cycles": 1,
            },
            "local": {"subset_runs": 0, "max_nfev": 30},
            "uncertainty": {"bootstrap": 100},
            "profile": {"runs": 2},
            "workers": 2,
            "supply_stage": {"enabled": False},
        }
    )
    result = fit_campaign(_generator_runs(truth), cfg)
    out = tmp / "params.json"
    write_params(out, result, cfg)
    return json.loads(out.read_text()), truth


def test_every_interval_covers_the_generator_or_is_flagged(structural):
    doc, _ = structural
    misses, trusted = [], []
    for name, true in COMPARED.items():
        p = doc["parameters"][name]
        lo, hi = p["ci95"]
        assert p["ci_method"].startswith("profile-likelihood"), (name, p["ci_method"])
        assert lo <= p["value"] <= hi, name
        covers = lo <= true <= hi
        if not covers and p["identified"]:
            misses.append((name, true, p["value"], lo, hi, p["reason"]))
        if covers and p["identified"]:
            trusted.append(name)
    assert not misses, misses
    assert len(trusted) >= IDENTIFIED_COVERING_MIN, trusted


def test_friction_force_band_covers_the_generator(structural):
    """The friction *force* means the same in both models, whatever f_s and f_c are
    called: its band must cover the generator's force at every speed, flagged or not
    (f_s and f_c are both flagged here). Measured on 2026-12-25 (b1fe965): the
    generator's 73.0, 76.0, 76.5 N lie 0.68-0.69 half-widths inside bands of +-18 N."""
    from pipeline.model.physics import friction

    doc, truth = structural
    rows = {round(r["v_m_s"], 6): r for r in doc["friction_curve"]}
    tv = truth.values()
    for v in SPEEDS:
        f_true = friction(
            v, tv["f_s"], tv["f_c"], tv["beta"], tv["mu"], tv["u_s"], tv["delta"], tv["u_e"],
            tv["u_tanh"],
        )
        row = rows[v]
        assert row["lo_n"] <= row["force_n"] <= row["hi_n"], row
        assert row["lo_n"] <= f_true <= row["hi_n"], (v, f_true, row)


def test_structural_mismatch_shows_in_the_fit_record(structural):
    """The generator's offsets and lag leave a misfit the fit must not hide: the trust
    record holds the subset refits of both splits, with a p-value per parameter."""
    doc, _ = structural
    p_min = load_fit_config().consistency.p_min
    splits = doc["fit"]["trust"]["subset_consistency"]
    assert {s["factor"] for s in splits} == {"supply_pressure_bar", "tank_volume_l"}
    low = {}
    for s in splits:
        assert len(s["groups"]) == 2 and s["dof"] == 1
        assert set(s["p_value"]) == set(FREE)
        for name, pv in s["p_value"].items():
            assert 0.0 <= pv <= 1.0, (s["factor"], name, pv)
            if pv < p_min:
                low.setdefault(name, []).append(s["factor"])
    # where the subsets disagree the interval is widened by their spread; measured: at
    # b1fe965 h_b between the tank volumes, p = 0.0007; with the settled exhaust line in
    # REPLAY and the trust stage's verdicts (2026-12-25) the lowest is h_b, p = 0.035,
    # above p_min, and no interval is widened by the subsets
    # and exactly those parameters have their interval widened by the subsets' spread
    for name in FREE:
        method = doc["parameters"][name]["ci_method"]
        assert ("subset-spread" in method) == (name in low), (name, method, low.get(name))


def test_end_stop_gains_cover_the_generator(structural):
    """The direct check's reference, measured from the force sensor at the stops, is a
    claim about the rig as well: within 1.96 of its stated uncertainty of the
    generator's gains, whose pressure sensors also lag by 1 ms and carry offsets (a
    fit over every stop sample read g_pa 0.94 % for 0.5 %, z 4.9)."""
    doc, _ = structural
    gains = doc["fit"]["trust"]["end_stop_gains"]["gains"]
    contradicted = []
    for name, col in (("g_pa", "p_a"), ("g_pb", "p_b")):
        g = gains[name]
        assert abs(g["measured"] - GAIN[col]) <= 1.96 * g["se_measured"], (name, g)
        # the stated interval covers the measurement, contradicted or not (widened to it
        # where it is contradicted)
        p = doc["parameters"][name]
        assert p["ci95"][0] <= g["measured"] <= p["ci95"][1], (name, p["ci95"], g)
        if g["contradicted"]:
            assert not p["identified"], name  # a contradicted gain is flagged
            contradicted.append(name)
    # the lag and offsets bias the fitted gains: measured on 2026-12-25 (b1fe965), g_pb
    # fitted -0.99 % against -0.30 % at the stops (z = -6.2), g_pa 1.16 % against 0.50 %
    # (z = 2.3, near the 1.96 threshold): g_pb at least must be contradicted
    assert "g_pb" in contradicted, gains
