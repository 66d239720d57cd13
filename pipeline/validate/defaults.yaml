# Defaults of the `validate:` section of params.yaml (eer validate).
validate:
  # replay: the logged valve events drive the model; predict: the model's own
  # controller (the bench program) from the operating point alone.
  modes: [replay, predict]
  # Model solver tolerances; supply_spacing as for fit.solver (1: the logged p_s sample
  # by sample, the replay the metrics are defined on).
  solver: {rtol: 1.0e-7, atol: 1.0e-9, supply_spacing: 1}
  # Controller threshold overrides for predict mode (names of the model's
  # ControllerSettings); empty = the bench program's documented thresholds.
  controller: {}
  # Replay mode's supply line: `measured` (the logged p_s is the boundary, like the
  # logged valve events) or `model` (the regulator model, as in predict mode).
  supply: measured
  workers: 2
