# Defaults of the `fit:` section of params.yaml (eer fit). A params.yaml in the
# project only needs the keys it changes; everything else comes from here.
fit:
  # Parameter set the fit starts from (a named set or a JSON/YAML file).
  start_set: yu2021-table1
  # Free parameters: start value (null = the start set's value), bounds, scale.
  # `log: true` samples the multi-start in log space (positive parameters spanning decades).
  # Names missing from the model's parameter set are an error that lists the valid ones.
  free:
    h_a: {min: 1.0, max: 300.0, log: true}
    h_b: {min: 1.0, max: 300.0, log: true}
    h_t: {min: 1.0, max: 200.0, log: true}
    f_s: {min: 10.0, max: 500.0}
    f_c: {min: 5.0, max: 400.0}
    beta: {min: 0.0, max: 2000.0}
    mu: {min: 0.0, max: 2000.0}
    u_s: {min: 3.0e-3, max: 0.1, log: true}
    A_sa: {min: 2.0e-6, max: 3.0e-4, log: true}
    A_sb: {min: 2.0e-6, max: 3.0e-4, log: true}
    A_ae: {min: 2.0e-7, max: 1.0e-4, log: true}
    A_et: {min: 1.0e-6, max: 3.0e-4, log: true}
    A_eo: {value: 2.0e-5, min: 1.0e-6, max: 3.0e-4, log: true}
    A_bo: {min: 1.0e-6, max: 3.0e-4, log: true}
    V0_a: {min: 1.0e-5, max: 2.0e-4, log: true}
    V0_b: {min: 1.0e-5, max: 2.0e-4, log: true}
    V_e: {min: 5.0e-6, max: 5.0e-4, log: true}
    d_v2: {min: 0.0, max: 0.05}
    d_v3: {min: 0.0, max: 0.05}
    g_pa: {min: -0.03, max: 0.03}
    g_pb: {min: -0.03, max: 0.03}
    g_pt: {min: -0.03, max: 0.03}
    # piston and rod mass: the force sensor reads the load's M du/dt only (docs/model.md)
    # bounded to what a 63/20 mm piston with a 0.3 m rod can weigh (0.74 kg of steel rod
    # plus the piston): unbounded, the fit used it to absorb other dynamics (5 kg)
    m_p: {min: 0.5, max: 3.0}
  # Supply line during the replay of stages 1-5: `measured` (the logged p_s is the
  # boundary, like the logged valve events, so regulator errors stay out of the rig
  # parameters; the regulator is then fitted in supply_stage) or `model`.
  supply: measured
  # Second stage (with supply: measured): the regulator model on the measured p_s,
  # rig parameters held. `set` fixes parameters for it (regulator 1 = proportional
  # regulator fed by a receiver, docs/model.md); `runs` a spread subset (0 = all).
  supply_stage:
    enabled: true
    set: {regulator: 1.0}
    free:
      A_reg: {min: 1.0e-6, max: 1.0e-3, log: true}
      p_band: {min: 1.0e3, max: 5.0e5, log: true}
      p_main: {min: 1.0e5, max: 2.0e6}
      A_main: {min: 1.0e-7, max: 1.0e-3, log: true}
      V_u: {min: 1.0e-4, max: 1.0, log: true}
      V_s: {min: 1.0e-5, max: 5.0e-3, log: true}
      dp_reg: {min: -3.0e4, max: 3.0e4}
    signals:
      p_s: {sigma: sensor, weight: 1.0}
    runs: 4
    decimate: 5
    local: {max_nfev: 15}
  # Residual signals and their scale [SI]: `sensor` = the accuracy in pipeline/sensors.py
  # (paper section 4: pressure 1 % of 1 MPa = 10 kPa, displacement 5 um, force 1.5 N).
  signals:
    x: {sigma: sensor, weight: 1.0}
    p_a: {sigma: sensor, weight: 1.0}
    p_b: {sigma: sensor, weight: 1.0}
    p_t: {sigma: sensor, weight: 1.0}
    # force: the rod force on the load; at the end stops the pneumatic force itself,
    # which ties the pressure gains (and so friction) to an absolute force; compared only
    # settled at a stop and in free motion (force_checks.force_residual_mask; docs/calibration.md)
    force: {sigma: sensor, weight: 1.0}
  # Measured first (eer identify, identify.json pooled over the fit runs): these are held
  # at their direct measurement and leave `free`; their intervals are the measurement's
  # (source "direct" in params.json). One the data cannot measure (no force channel,
  # no settled stops, no closed-tank phase) is fitted instead if `free` lists it, else
  # held at the start set's value; the fit never fails for it (docs/calibration.md).
  direct: [g_pa, g_pb, m_p, h_t, f_s, f_c, beta, mu, u_s]
  # Model discrepancy: after the global stage each signal's scale becomes
  # sqrt(sigma^2 + rms_residual^2) so that no signal's model error swamps the
  # others (the sensor accuracy stays the floor). `none` keeps the sensor accuracy.
  discrepancy: rms
  # Residuals on every `decimate`-th sample of the 1 kHz base (the model still ticks at
  # 1 kHz; uncertainty counts the autocorrelation of the decimated residuals).
  decimate: 5
  # Model solver tolerances during the fit. supply_spacing [ticks]: 1 replays the logged
  # p_s sample by sample; N > 1 makes it a least-squares line with a knot every N ticks
  # and at every tick of its sags (steps then span the ticks between knots; 1.5x fewer
  # right-hand sides near the optimum; docs/model.md, "The knotted boundary").
  solver: {rtol: 1.0e-7, atol: 1.0e-9, supply_spacing: 1}
  # Finite differences: relative step per parameter (step = rel_step * max(|value|, abs_floor)).
  # refresh_every: full forward differences every that many Jacobians, Broyden
  # rank-one updates in between (1 = always full).
  fd: {rel_step: 1.0e-3, abs_floor: 1.0e-12, check: true, check_factor: 4.0, check_tol: 0.2,
       refresh_every: 4}
  # Global stage: seeded Sobol starts screened on a subset of runs, then short
  # local fits from the best few. `chains` of their end points (best first) each go
  # through the local stage's run-subset phase; the chain that ends lowest there
  # (on common signal scales) goes on over all fit runs (1: the best end point only).
  multistart:
    n_starts: 12
    n_local: 2
    local_max_nfev: 8
    screen_runs: 6
    screen_decimate: 20
    screen_cycles: 2
    seed: 20210218
    chains: 2
  # Local stage: first on `subset_runs` runs spread over the factorial (up to
  # subset_max_nfev evaluations; 0 = skip), then the signal scales are renewed at that
  # optimum and the fit goes on over all fit runs (up to max_nfev evaluations).
  # accept_nfev_limit: write a fit stopped by max_nfev, marked "stopped-at-nfev-limit"
  # restart_min_nfev: a phase that stops by a tolerance (xtol, ftol, gtol) with at least
  # this many evaluations of its budget left starts again from its optimum with fresh
  # forward differences, since a Broyden-updated Jacobian can stall the trust region
  # far from the optimum (0 = never; objective.minimize)
  # finish_chains: how many chains (best first at the end of the run-subset phase) go on
  # over all fit runs, each with max_nfev evaluations; the lowest at the end on common
  # signal scales is the fit (1: the best only; 2: the basin check, about twice the
  # all-runs phase's time; docs/calibration.md, "The basin check")
  local: {subset_runs: 6, subset_max_nfev: 40, max_nfev: 40, ftol: 1.0e-6, xtol: 1.0e-6,
          gtol: 1.0e-8, accept_nfev_limit: true, restart_min_nfev: 4, finish_chains: 1}
  # Uncertainty: autocorrelation-based effective sample size (always), plus a
  # bootstrap over runs (one Gauss-Newton step from the optimum per resample).
  # boundary_noise: realisations of fresh sensor noise on the measured boundary p_s
  # whose parameter shifts are added to the standard errors (0 = none; trust/boundary_noise.py).
  uncertainty: {bootstrap: 200, seed: 7, max_lag: 2000, boundary_noise: 4}
  # Profile likelihood (ci95, identified): on `runs` runs spread over the campaign, cut
  # to `cycles` cycles, every `decimate`-th sample; each profile point is a warm-started
  # refit of the other parameters of at most `max_nfev` evaluations (trust/profile_likelihood.py).
  # runs: 0 profiles on every fit run (the deeper, slower analysis).
  profile: {enabled: true, runs: 4, cycles: 2, decimate: 10, max_nfev: 4, centre_nfev: 8}
  # Subset consistency: refits of the runs grouped by supply pressure and by tank
  # volume (at most `max_nfev` evaluations each); where the groups disagree (p < p_min)
  # the interval is widened by their spread. `weights`: also move the weight of each
  # signal and each phase of the stroke (x4, x1/4, Gauss-Newton, no simulation); where
  # the optimum moves beyond its noise (family-wise level `alpha` per parameter,
  # Bonferroni over the groups) the interval is widened by the shift and the parameter
  # is not identified (trust/subsets.py).
  consistency: {enabled: true, max_nfev: 4, min_runs: 2, p_min: 0.01, weights: true,
                alpha: 0.05}
  # Poor identification: relative stderr above this, or |corr| above corr_max.
  flags: {rel_stderr_max: 0.5, corr_max: 0.95}
  # Held-out runs: `default` (the fixed split below), `none`, or a list of run ids.
  holdout: default
  workers: 2
