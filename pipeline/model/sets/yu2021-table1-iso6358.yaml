# Overlay on yu2021-table1: the ISO 6358 flow model (sonic conductance C and
# critical pressure ratio b per path) instead of the nozzle of Eq. 1. The C and b
# are marked for fitting instead of the areas. Only the changed fields are listed.
schema: eer-params-overlay/1
name: yu2021-table1-iso6358
base: yu2021-table1
parameters:
  flow_model:
    value: 1.0
    provenance: 'yu2021-table1-iso6358: ISO 6358'
  A_reg:
    vary: false
  A_sa:
    vary: false
  A_sb:
    vary: false
  A_ae:
    vary: false
  A_ea:
    vary: false
  A_et:
    vary: false
  A_eo:
    vary: false
  A_bo:
    vary: false
  C_reg:
    vary: true
  C_sa:
    vary: true
  C_sb:
    vary: true
  C_ae:
    vary: true
  C_ea:
    vary: true
  C_et:
    vary: true
  C_eo:
    vary: true
  C_bo:
    vary: true
  b_sa:
    vary: true
  b_sb:
    vary: true
  b_ae:
    vary: true
