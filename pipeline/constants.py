"""Physical constants and reference states shared by every module [SI].

One name per thing: the symbols follow the paper (Yu et al. 2021, Table 1).
"""

from __future__ import annotations

#: Specific gas constant of air [J/(kg K)] (paper Table 1).
R_AIR = 287.0
#: Ratio of specific heats of air [-] (paper Table 1).
KAPPA = 1.4
#: Specific heat at constant volume [J/(kg K)].
C_V = R_AIR / (KAPPA - 1.0)
#: Specific heat at constant pressure [J/(kg K)].
C_P = KAPPA * C_V

#: ANR reference state of flow meters, the "standard reference atmosphere" of
#: ISO 8778 (20 °C, 100 kPa, 65 % relative humidity): pressure [Pa] and temperature [K].
P_ANR = 100_000.0
T_ANR = 293.15
#: Density of air at the ANR reference state [kg/m^3]: 1.185, the value ISO 8778 gives
#: for its standard reference atmosphere and ISO 6358-1 uses as the reference density
#: rho_0 of its flow equations (model.physics.RHO0). It is the standards' humid air, not
#: dry air as an ideal gas: P_ANR / (R_AIR T_ANR) would be 1.18858. L/min ANR -> kg/s
#: at ingest, normal litres in energy and design, and the model's ISO 6358 flows all
#: use this one value.
RHO_ANR = 1.185

#: Standard atmosphere [Pa], used only when a file gives no ambient pressure.
P_STD = 101_325.0
