# Defaults of the `validate:` section of params.yaml (eer validate).
validate:
  # replay: the logged valve events drive the model; predict: the model's own
  # controller (the bench program) from the operating point alone.
  modes: [replay, predict]
  # Model solver tolerances.
  solver: {rtol: 1.0e-7, atol: 1.0e-9}
  # Controller threshold overrides for predict mode (names of the model's
  # ControllerSettings); empty = the bench program's documented thresholds.
  controller: {}
  workers: 2
