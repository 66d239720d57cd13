# Overlay on yu2021-table1: the stick law of the friction (exact sgn(u) with a stick
# state at u = 0, Karnopp-style; docs/model.md "Friction") instead of the tanh-smoothed
# sign, so that a stalled piston stands still until the applied force exceeds f_s.
# Only the changed fields are listed. Meant with `fit.stall_hold_bound: true`
# (docs/calibration.md, "Stall holds in the fit").
schema: eer-params-overlay/1
name: yu2021-table1-stick
base: yu2021-table1
parameters:
  u_tanh:
    value: 0.0
    provenance: stick law (u_tanh = 0, docs/model.md 'Friction')
