# Parameter set yu2021-table1: Yu et al. 2021 (Sustainability 13(4), 1645), Table 1,
# plus documented engineering defaults for everything Table 1 does not give (each
# provenance says which). All values SI; min/max are the inclusive bounds a fit may
# use; vary marks rig properties sensible to fit (the calibration default).
#
# Format eer-params/1 (docs/contracts.md), so `eer simulate --params` reads this file
# as it is; pipeline.model.ParameterSet.named("yu2021-table1") reads it strictly: every
# parameter of pipeline.model.layout.PARAM_NAMES, every field below, nothing else.
# Floats are written as Python's repr, so they load bit for bit.
schema: eer-params/1
name: yu2021-table1
parameters:
  R:
    value: 287.0
    unit: J/(kg K)
    min: 280.0
    max: 295.0
    vary: false
    provenance: Yu 2021 Table 1
    description: specific gas constant of air
  kappa:
    value: 1.4
    unit: '-'
    min: 1.3
    max: 1.45
    vary: false
    provenance: Yu 2021 Table 1
    description: ratio of specific heats of air
  h_a:
    value: 30.0
    unit: W/(m^2 K)
    min: 0.0
    max: 500.0
    vary: true
    provenance: Yu 2021 Table 1
    description: wall heat transfer coefficient, chamber a
  h_b:
    value: 20.0
    unit: W/(m^2 K)
    min: 0.0
    max: 500.0
    vary: true
    provenance: Yu 2021 Table 1
    description: wall heat transfer coefficient, chamber b
  h_t:
    value: 20.0
    unit: W/(m^2 K)
    min: 0.0
    max: 500.0
    vary: true
    provenance: Yu 2021 Table 1
    description: wall heat transfer coefficient, tank
  h_e:
    value: 20.0
    unit: W/(m^2 K)
    min: 0.0
    max: 500.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): as h_t'
    description: wall heat transfer coefficient, exhaust line
  h_s:
    value: 20.0
    unit: W/(m^2 K)
    min: 0.0
    max: 500.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): as h_t'
    description: wall heat transfer coefficient, supply line
  f_s:
    value: 110.0
    unit: N
    min: 0.0
    max: 1000.0
    vary: true
    provenance: Yu 2021 Table 1 (F_s)
    description: maximum static (break-away) friction force
  f_c:
    value: 80.0
    unit: N
    min: 0.0
    max: 1000.0
    vary: true
    provenance: Yu 2021 Table 1 (F_c)
    description: Coulomb friction force
  beta:
    value: 10.0
    unit: N s/m
    min: 0.0
    max: 5000.0
    vary: true
    provenance: Yu 2021 Table 1
    description: viscous friction coefficient below u_e
  mu:
    value: 5.0
    unit: N s/m
    min: 0.0
    max: 5000.0
    vary: false
    provenance: Yu 2021 Table 1 (dynamic friction factor)
    description: viscous friction slope above u_e (Eq. 10, made continuous)
  u_s:
    value: 0.01
    unit: m/s
    min: 0.0001
    max: 0.1
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): inside the paper''s range 0.0001-0.1 m/s'
    description: Stribeck velocity
  delta:
    value: 1.0
    unit: '-'
    min: 0.5
    max: 2.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): inside the paper''s range 0.5-2'
    description: Stribeck exponent
  u_e:
    value: 0.1
    unit: m/s
    min: 0.001
    max: 2.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): Eq. 10 gives no value'
    description: critical velocity of Eq. 10
  u_tanh:
    value: 0.001
    unit: m/s
    min: 0.0
    max: 0.01
    vary: false
    provenance: numerical regularisation (not physics)
    description: 'velocity scale of the tanh that smooths sgn(u) in Eq. 10 (no stick state); 0: exact sgn(u) with a stick state at u = 0 (Karnopp-style, docs/model.md ''Friction'')'
  m_p:
    value: 0.0
    unit: kg
    min: 0.0
    max: 20.0
    vary: true
    provenance: Yu 2021 Table 1 (M lumps every moving mass into the load)
    description: 'mass of piston and rod: moves with the load but acts on the cylinder side of the force sensor (the sensor reads the load''s M du/dt, not (M + m_p) du/dt)'
  flow_model:
    value: 0.0
    unit: flag
    min: 0.0
    max: 1.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): Eq. 1 (nozzle) as in the paper'
    description: 0 = nozzle Eq. 1 (areas A_*), 1 = ISO 6358 (C_*, b_*)
  isothermal:
    value: 0.0
    unit: flag
    min: 0.0
    max: 1.0
    vary: false
    provenance: Yu 2021 Table 1 gives h_a, h_b, h_t, so the energy equations are used
    description: 1 = isothermal volumes (assumption 5 of the paper), 0 = Eqs. 4-7, 11
  r_lam:
    value: 0.995
    unit: '-'
    min: 0.9
    max: 0.9999
    vary: false
    provenance: numerical regularisation (not physics)
    description: pressure ratio above which every flow is linear in the pressure difference
  A_reg:
    value: 5.0e-05
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): AR5000-class regulator, rated about 5000 L/min ANR'
    description: effective area, regulator -> supply line (the regulator, FRL and supply hose)
  A_sa:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, supply line -> chamber a through Val2 (energised)
  A_sb:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, supply line -> chamber b through Val3 (energised)
  A_ae:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, chamber a -> exhaust line through the meter-out restrictor and Val2 (restricted direction)
  A_ea:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, exhaust line -> chamber a through the one-way restrictor's check (free direction)
  A_et:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, exhaust line -> tank through Val1 (energised) and the check valve
  A_eo:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, exhaust line -> silencer (ambient) through Val1 (de-energised)
  A_bo:
    value: 0.0001
    unit: m^2
    min: 0.0
    max: 0.001
    vary: true
    provenance: Yu 2021 Table 1 (A_e, the same for all ports by the paper's assumption 2)
    description: effective area, chamber b -> silencer (ambient) through Val3 (de-energised)
  # C = A * D / (rho0 * sqrt(T0)), A = A_reg, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_reg:
    value: 9.960612295641314e-08
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_reg'
    description: sonic conductance (ISO 6358), regulator -> supply line (the regulator, FRL and supply hose)
  # C = A * D / (rho0 * sqrt(T0)), A = A_sa, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_sa:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_sa'
    description: sonic conductance (ISO 6358), supply line -> chamber a through Val2 (energised)
  # C = A * D / (rho0 * sqrt(T0)), A = A_sb, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_sb:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_sb'
    description: sonic conductance (ISO 6358), supply line -> chamber b through Val3 (energised)
  # C = A * D / (rho0 * sqrt(T0)), A = A_ae, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_ae:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_ae'
    description: sonic conductance (ISO 6358), chamber a -> exhaust line through the meter-out restrictor and Val2 (restricted direction)
  # C = A * D / (rho0 * sqrt(T0)), A = A_ea, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_ea:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_ea'
    description: sonic conductance (ISO 6358), exhaust line -> chamber a through the one-way restrictor's check (free direction)
  # C = A * D / (rho0 * sqrt(T0)), A = A_et, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_et:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_et'
    description: sonic conductance (ISO 6358), exhaust line -> tank through Val1 (energised) and the check valve
  # C = A * D / (rho0 * sqrt(T0)), A = A_eo, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_eo:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_eo'
    description: sonic conductance (ISO 6358), exhaust line -> silencer (ambient) through Val1 (de-energised)
  # C = A * D / (rho0 * sqrt(T0)), A = A_bo, D = (2/2.4)^(1/0.4) sqrt(2.8/(287*2.4)),
  # rho0 = 1.185 kg/m^3 and T0 = 293.15 K (ISO 6358's reference): model.params.area_to_conductance
  C_bo:
    value: 1.9921224591282627e-07
    unit: m^3/(s Pa)
    min: 0.0
    max: 1.0e-05
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): ISO 6358 conductance with the choked flow of A_bo'
    description: sonic conductance (ISO 6358), chamber b -> silencer (ambient) through Val3 (de-energised)
  b_reg:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), regulator -> supply line (the regulator, FRL and supply hose)
  b_sa:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), supply line -> chamber a through Val2 (energised)
  b_sb:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), supply line -> chamber b through Val3 (energised)
  b_ae:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), chamber a -> exhaust line through the meter-out restrictor and Val2 (restricted direction)
  b_ea:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), exhaust line -> chamber a through the one-way restrictor's check (free direction)
  b_et:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), exhaust line -> tank through Val1 (energised) and the check valve
  b_eo:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), exhaust line -> silencer (ambient) through Val1 (de-energised)
  b_bo:
    value: 0.528
    unit: '-'
    min: 0.0
    max: 0.99
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): the ideal nozzle''s critical ratio'
    description: critical pressure ratio (ISO 6358), chamber b -> silencer (ambient) through Val3 (de-energised)
  p_crack:
    value: 5000.0
    unit: Pa
    min: 0.0
    max: 100000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): typical cracking pressure of a small check valve'
    description: cracking pressure of the check valve before the tank
  V0_a:
    value: 3.0e-05
    unit: m^3
    min: 1.0e-06
    max: 0.0005
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): port, cushion and about 1 m of 6 mm tube'
    description: dead volume of chamber a (at x = 0)
  V0_b:
    value: 3.0e-05
    unit: m^3
    min: 1.0e-06
    max: 0.0005
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): port, cushion and about 1 m of 6 mm tube'
    description: dead volume of chamber b (at x = L)
  V_e:
    value: 3.0e-05
    unit: m^3
    min: 0.0
    max: 0.0005
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): about 1 m of 6 mm tube'
    description: volume of the exhaust line between Val2, Val1 and the check valve (0 = quasi-steady junction, docs/model.md)
  V_s:
    value: 0.0005
    unit: m^3
    min: 1.0e-05
    max: 0.005
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): filter-regulator-lubricator bowls and supply hose'
    description: volume of the supply line after the regulator
  S_e:
    value: 0.02
    unit: m^2
    min: 0.0001
    max: 1.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): wall of about 1 m of 6 mm tube'
    description: heat transfer area of the exhaust line
  S_s:
    value: 0.1
    unit: m^2
    min: 0.0001
    max: 10.0
    vary: false
    provenance: engineering default (not in Yu 2021 Table 1)
    description: heat transfer area of the supply line
  k_St:
    value: 5.81
    unit: '-'
    min: 4.8
    max: 20.0
    vary: false
    provenance: 'engineering default (not in Yu 2021 Table 1): cylindrical tank, height = 2 diameters'
    description: tank wall area S_t = k_St V_t^(2/3)
  d_v1:
    value: 0.015
    unit: s
    min: 0.0
    max: 0.1
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): typical 3/2 solenoid valve response'
    description: switching delay of Val1 (command to flow)
  d_v2:
    value: 0.015
    unit: s
    min: 0.0
    max: 0.1
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): typical 3/2 solenoid valve response'
    description: switching delay of Val2 (command to flow)
  d_v3:
    value: 0.015
    unit: s
    min: 0.0
    max: 0.1
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): typical 3/2 solenoid valve response'
    description: switching delay of Val3 (command to flow)
  dp_reg:
    value: 0.0
    unit: Pa
    min: -50000.0
    max: 50000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): an ideal regulator delivers its setting'
    description: offset of the regulated pressure from the setting
  tau_qs:
    value: 0.02
    unit: s
    min: 0.0
    max: 0.5
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): response of a thermal mass-flow sensor (tens of ms)'
    description: time constant of the supply flow sensor (first-order lag; 0 = ideal)
  tau_qt:
    value: 0.02
    unit: s
    min: 0.0
    max: 0.5
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): response of a thermal mass-flow sensor (tens of ms)'
    description: time constant of the tank flow sensor (first-order lag; 0 = ideal)
  regulator:
    value: 0.0
    unit: flag
    min: 0.0
    max: 1.0
    vary: false
    provenance: Yu 2021 Fig. 1 (an ideal regulated source)
    description: 'regulator model: 0 ideal source at the setting + dp_reg behind A_reg; 1 proportional regulator (A_reg fully open p_band below its set point) fed by a receiver V_u that the main p_main refills through A_main'
  p_band:
    value: 50000.0
    unit: Pa
    min: 1000.0
    max: 500000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): proportional band of a diaphragm regulator'
    description: 'regulator model 1: droop below the set point at which A_reg is fully open'
  p_main:
    value: 900000.0
    unit: Pa
    min: 100000.0
    max: 2000000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): workshop compressed-air main, 9 bar gauge'
    description: 'regulator model 1: pressure of the main that feeds the receiver (gauge)'
  A_main:
    value: 2.0e-05
    unit: m^2
    min: 1.0e-07
    max: 0.001
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): feed hose of the bench''s receiver'
    description: 'regulator model 1: effective area from the main into the receiver'
  V_u:
    value: 0.02
    unit: m^3
    min: 0.0001
    max: 1.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a 20 L receiver upstream of the regulator'
    description: 'regulator model 1: receiver volume upstream of the regulator'
  g_pa:
    value: 0.0
    unit: '-'
    min: -0.03
    max: 0.03
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a calibrated sensor (paper section 4: 1 % accuracy)'
    description: 'gain error of the p_a sensor: reading - p_amb = (1 + g) (p_a - p_amb)'
  g_pb:
    value: 0.0
    unit: '-'
    min: -0.03
    max: 0.03
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a calibrated sensor (paper section 4: 1 % accuracy)'
    description: 'gain error of the p_b sensor: reading - p_amb = (1 + g) (p_b - p_amb)'
  g_pt:
    value: 0.0
    unit: '-'
    min: -0.03
    max: 0.03
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a calibrated sensor (paper section 4: 1 % accuracy)'
    description: 'gain error of the p_t sensor: reading - p_amb = (1 + g) (p_t - p_amb)'
  g_ps:
    value: 0.0
    unit: '-'
    min: -0.03
    max: 0.03
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a calibrated sensor (paper section 4: 1 % accuracy)'
    description: 'gain error of the p_s sensor: reading - p_amb = (1 + g) (p_s - p_amb)'
  o_pa:
    value: 0.0
    unit: Pa
    min: -20000.0
    max: 20000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a zeroed sensor (a transmitter''s zero drifts by ~0.1-0.5 % of its 1 MPa span)'
    description: 'zero offset of the p_a sensor: reading - p_amb = (1 + g) (p_a - p_amb) + o'
  o_pb:
    value: 0.0
    unit: Pa
    min: -20000.0
    max: 20000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a zeroed sensor (a transmitter''s zero drifts by ~0.1-0.5 % of its 1 MPa span)'
    description: 'zero offset of the p_b sensor: reading - p_amb = (1 + g) (p_b - p_amb) + o'
  o_pt:
    value: 0.0
    unit: Pa
    min: -20000.0
    max: 20000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a zeroed sensor (a transmitter''s zero drifts by ~0.1-0.5 % of its 1 MPa span)'
    description: 'zero offset of the p_t sensor: reading - p_amb = (1 + g) (p_t - p_amb) + o'
  o_ps:
    value: 0.0
    unit: Pa
    min: -20000.0
    max: 20000.0
    vary: true
    provenance: 'engineering default (not in Yu 2021 Table 1): a zeroed sensor (a transmitter''s zero drifts by ~0.1-0.5 % of its 1 MPa span)'
    description: 'zero offset of the p_s sensor: reading - p_amb = (1 + g) (p_s - p_amb) + o'
