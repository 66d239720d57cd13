"""The basin check (``fit.local.finish_chains``): several chains finished over all runs.

On the sample campaign the chain that the run-subset phase ranks first can end, over
all fit runs, in a worse optimum than the runner-up (docs/calibration.md, "The basin
check"). With ``finish_chains: 2`` both go on over every fit run and the one that ends
lower on common signal scales is the fit. Checked here on a small real problem
(three sample-campaign runs cut after two cycles): both chains are finished and
recorded, the fit is the one that ends lowest, and its end point is the one written.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import RAW
from test_calibrate_robustness import FREE, RUNS, START, _Cut

from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.fitting import fit_campaign
from pipeline.calibrate.params_file import params_document
from pipeline.config import ConfigError
from pipeline.ingest import read_run


def _cfg(**local):
    return load_fit_config(
        overrides={
            "start_set": str(START),
            "free": FREE,
            "multistart": {"n_starts": 6, "n_local": 2, "local_max_nfev": 4, "chains": 2,
                           "screen_runs": 3, "screen_cycles": 1},
            "local": {"subset_runs": 1, "subset_max_nfev": 6, "max_nfev": 10, **local},
            "uncertainty": {"bootstrap": 20},
            "profile": {"enabled": False},
            "consistency": {"enabled": False},
            "workers": 2,
            "supply_stage": {"enabled": False},
        }
    )


@pytest.fixture(scope="module")
def basin_fit():
    runs = [_Cut(read_run(RAW / f"{r}.mcap")) for r in RUNS]
    cfg = _cfg(finish_chains=2)
    return params_document(fit_campaign(runs, cfg), cfg)


def test_both_chains_finish_and_the_lowest_is_the_fit(basin_fit):
    chains = basin_fit["fit"]["local_subset"]["chains"]
    assert len(chains) == 2 and all("finished" in c for c in chains)
    costs = [c["finished"]["cost_common"] for c in chains]
    chosen = [c["chosen"] for c in chains]
    assert chosen.count(True) == 1 and chosen[int(np.argmin(costs))]
    fin = chains[chosen.index(True)]["finished"]
    names = basin_fit["fit"]["free"]
    written = [basin_fit["parameters"][n]["value"] for n in names]
    assert written == pytest.approx(fin["value"], rel=1e-12)
    for c in chains:  # each went on over every fit run with its own budget
        assert 0 < c["finished"]["nfev"] <= 10 + 4  # max_nfev (+ a restart's few)


def test_more_chains_to_finish_than_carried_is_a_config_error():
    with pytest.raises(ConfigError, match="finish_chains"):
        load_fit_config(overrides={"local": {"finish_chains": 3},
                                   "multistart": {"chains": 2}})


def test_a_chain_whose_model_fails_is_left_out(monkeypatch):
    """A chain whose all-runs phase fails (the model fails at its end point) leaves the
    basin check to the others, and the fit is the best of those."""
    from types import SimpleNamespace

    from conftest import two_signal_run

    from pipeline.calibrate import fitting
    from pipeline.errors import FitError

    meas, _item, residuals = two_signal_run(200, 5)

    class Chain:
        n_fail = n_jac = n_broyden = 0

        def __init__(self, err):
            self.err = err
            self.resid = residuals()

        def sims_at(self, v):
            return [meas + self.err * (1.0 + float(np.sum(v)))]

    def phase(obj, cfg, start, lower, upper, quiet, label=""):
        if obj.err.max() > 1e3:  # this chain's model fails
            raise FitError(f"{label}model fails at the fitted values")
        return SimpleNamespace(values=start * 0.5, out=SimpleNamespace(nfev=3, success=True))

    monkeypatch.setattr(fitting, "_all_runs_phase", phase)
    chains = [(Chain(np.array([1e-4, 2e3])), np.ones(2), {"nfev": 6}, np.ones(2)),
              (Chain(np.array([5e-4, 5e2])), np.ones(2), {"nfev": 6}, np.ones(2))]
    cfg = SimpleNamespace(local=SimpleNamespace(finish_chains=2))
    said = []
    obj, fit, log = fitting._finish_chains(chains, cfg, None, None, said.append, True)
    assert obj is chains[1][0] and np.array_equal(fit.values, np.full(2, 0.5))
    assert "finished" not in log["chains"][0] and log["chains"][1]["chosen"]
    assert any("left out of the basin check" in m for m in said)
    # every chain failing is the fit's failure
    chains[1][0].err = np.array([5e-4, 5e3])
    with pytest.raises(FitError, match="model fails"):
        fitting._finish_chains(chains, cfg, None, None, said.append, True)


def test_the_report_says_which_chain_is_the_fit(basin_fit):
    """The report's trust section names the chain that ended lowest and each finished
    chain's cost, as params.json records them."""
    from pipeline.report.trust_section import basin_lines

    chains = basin_fit["fit"]["local_subset"]["chains"]
    (line,) = basin_lines(basin_fit["fit"])
    k = 1 + [c["chosen"] for c in chains].index(True)
    assert line.startswith("Basin check:")
    assert f"chain {k} ended lowest and is the fit" in line
    for c in chains:
        assert f"{c['finished']['cost_common']:.6g} after {c['finished']['nfev']}" in line


def test_the_report_warns_when_one_unconverged_chain_went_on(basin_fit):
    """Without the basin check, a fit stopped at its evaluation limit is said to be able
    to end in another optimum elsewhere, with the setting that checks it; a converged one
    is not warned of, and a fit with one chain gets no sentence."""
    from pipeline.report.trust_section import basin_lines
    from pipeline.schema import FIT_STATUS_NFEV

    chains = [{k: v for k, v in c.items() if k != "finished"}
              for c in basin_fit["fit"]["local_subset"]["chains"]]
    fit = {"status": FIT_STATUS_NFEV, "local_subset": {"chains": chains}}
    (line,) = basin_lines(fit)
    assert line.startswith("No basin check:") and "another optimum" in line
    assert "finish_chains: 2" in line
    (line,) = basin_lines({**fit, "status": "success"})
    assert "another optimum" not in line
    assert basin_lines({"status": FIT_STATUS_NFEV, "local_subset": {}}) == []
