# Parameters of the pipeline's stages, grouped by stage (DVC tracks this file).
# Every stage also has packaged defaults (pipeline/<stage>/defaults.yaml): a key left
# out here takes its default.

# eer fit: the dynamic fit of what the data cannot measure directly (docs/calibration.md).
# The gains, m_p, friction law and h_t are measured by eer identify and held (fit.direct);
# their entries under `free` are the fallback for a campaign that cannot measure them.
fit:
  start_set: yu2021-table1
  free:
    h_a: {min: 1.0, max: 300.0, log: true}
    h_b: {min: 1.0, max: 300.0, log: true}
    h_t: {min: 1.0, max: 200.0, log: true}
    f_s: {min: 10.0, max: 500.0}
    f_c: {min: 5.0, max: 400.0}
    beta: {min: 0.0, max: 2000.0}
    mu: {min: 0.0, max: 2000.0}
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
    m_p: {min: 0.5, max: 3.0}
  direct: [g_pa, g_pb, m_p, h_t, f_s, f_c, beta, mu, u_s]
  supply: measured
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
    runs: 4
    local: {max_nfev: 15}
  signals:
    x: {sigma: sensor, weight: 1.0}
    p_a: {sigma: sensor, weight: 1.0}
    p_b: {sigma: sensor, weight: 1.0}
    p_t: {sigma: sensor, weight: 1.0}
    force: {sigma: sensor, weight: 1.0}
  discrepancy: rms
  decimate: 5
  solver: {rtol: 1.0e-7, atol: 1.0e-9}
  fd: {rel_step: 1.0e-3, check: true, check_factor: 4.0, check_tol: 0.2, refresh_every: 4}
  multistart: {n_starts: 12, n_local: 2, local_max_nfev: 8, screen_runs: 6,
               screen_decimate: 20, screen_cycles: 2, seed: 20210218}
  # accept_nfev_limit: a fit stopped by max_nfev is written, marked
  # status "stopped-at-nfev-limit" and success false (docs/calibration.md)
  local: {subset_runs: 6, subset_max_nfev: 40, max_nfev: 40, ftol: 1.0e-6, xtol: 1.0e-6,
          accept_nfev_limit: true}
  uncertainty: {bootstrap: 200, seed: 7}
  flags: {rel_stderr_max: 0.5, corr_max: 0.95}
  holdout: default
  workers: 2

# eer validate: metrics of the fitted set, replay and predict modes
validate:
  modes: [replay, predict]
  solver: {rtol: 1.0e-7, atol: 1.0e-9}
  controller: {}
  workers: 2
