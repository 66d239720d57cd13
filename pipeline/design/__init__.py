"""``eer design``: the settings a user should run, chosen from the calibrated model.

The paper's closing step (Yu et al. 2021, section 6: "the parameters should be
optimized based on requirements"): predict a space of operating points with the
fitted model (predict mode, exactly as ``eer validate`` does it), put a 95 %
band on every prediction from the fit's uncertainty, mark the Pareto front of
efficiency against the three-cycle time, and recommend the best point under the
user's constraints.

Modules: ``space`` (factors, SPEC, the fitted campaign's ranges), ``campaign``
(the fit runs' metadata), ``evaluate`` (one point: simulate, cycles, energy),
``draws`` (parameter sets from the fit's uncertainty), ``table`` (the design
table and its bands), ``pareto``, ``recommend``, ``search`` (grid or NSGA-II),
``html`` and ``figures`` (outputs), ``report_section`` (for ``eer report``),
``cli``. Docs: ``docs/design.md``.

``eer next`` (which runs would identify the parameters the fit left unidentified)
lives here too: ``next_plan`` (the fit's covariance, residual model and targets),
``next_info`` (a candidate's information), ``next_choice`` (greedy D-optimality),
``next_outputs`` and ``next_html``, ``next_cli``. Docs: ``docs/next.md``.
"""
