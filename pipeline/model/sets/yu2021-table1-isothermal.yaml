# Overlay on yu2021-table1: isothermal gas volumes (the paper's assumption 5)
# instead of the energy equations. Only the changed fields are listed.
schema: eer-params-overlay/1
name: yu2021-table1-isothermal
base: yu2021-table1
parameters:
  isothermal:
    value: 1.0
    provenance: Yu 2021 assumption 5 (isothermal process)
