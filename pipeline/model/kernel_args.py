"""The compiled kernel's arguments, packed into typed named tuples.

numba compiles a ``collections.namedtuple`` as a struct of typed fields: passing one
costs nothing over passing its fields, and a field is read by name, so that no two
arguments of the same type can be swapped silently. Each tuple here groups what one
caller hands the kernel or what one stage of :func:`pipeline.model.solver.run_kernel`
hands the next. The field types must stay the same from call to call (a float where a
float was, an int64 array where one was): numba compiles one specialisation per
combination of types.
"""

from __future__ import annotations

from collections import namedtuple

#: What drives the rig in one simulation (the experiment, as the kernel takes it):
#: ``tk`` the tick boundaries = output times [s], increasing; ``mode`` 0 PREDICT (the
#: bench controller runs) or 1 REPLAY; ``sched_t`` the replayed valve events' times [s]
#: and ``sched_v`` their (n_events, 3) valve states (1.0 energised); ``n_cycles``
#: PREDICT exactly this many cycles (0: the bench's stop rules); ``ps_in`` the measured
#: supply pressure on ``tk`` [Pa abs] or an empty array; ``ps_knot`` (int64) for each
#: tick the first knot of a knotted ``ps_in`` at or after it, or an empty array
#: (:func:`pipeline.model.solver.run_kernel` documents each).
Drive = namedtuple("Drive", "tk mode sched_t sched_v n_cycles ps_in ps_knot")

#: Solver settings of one simulation: ``rtol`` [-], ``atol`` (times the state scale),
#: ``h0`` the first trial step [s]; flags ``record_states``, ``stop_at_end``,
#: ``span_ticks``, ``settle_line``, ``order3`` (Bogacki-Shampine 3(2) in motion),
#: ``implicit_at_rest`` (Rosenbrock-W while the piston is held)
#: (:func:`pipeline.model.solver.run_kernel` documents each).
KernelOptions = namedtuple(
    "KernelOptions",
    "rtol atol h0 record_states stop_at_end span_ticks settle_line order3 implicit_at_rest",
)

#: The tick loop's settings, derived once per run by ``run_kernel``: ``rtol``,
#: ``atol_vec`` the per-state absolute tolerance, ``h0`` [s], ``record_states``,
#: ``stop_at_end``, ``supply_input`` (a measured p_s is the boundary), ``span`` (steps
#: span ticks), ``implicit_at_rest`` (Rosenbrock-W while the piston is held),
#: ``settle`` (the cut-off exhaust line is held at ambient) within ``settle_p`` [Pa],
#: ``order3``, ``dense_w`` the dense-output weights of the explicit method, ``tick``
#: the controller period [s], ``knotted`` (the supply input is knotted).
LoopSettings = namedtuple(
    "LoopSettings",
    "rtol atol_vec h0 record_states stop_at_end supply_input span implicit_at_rest "
    "settle settle_p order3 dense_w tick knotted",
)

#: The bench's sensors and valves around the model: ``p_amb`` [Pa abs]; ``gain`` and
#: ``offset`` [-, Pa] of the four pressure sensors (p_a, p_b, p_t, p_s); ``delays`` the
#: valves' dead times [s]; ``target`` the controller's :data:`Target`.
Bench = namedtuple("Bench", "p_amb gain offset delays target")

#: Valve memory of the tick loop, all (3,) float arrays: ``cmd`` the commands,
#: ``phys`` the physical states (1.0 energised), ``pend_t`` [s] and ``pend_v`` the
#: switch each valve has pending (``inf``: none).
Valves = namedtuple("Valves", "cmd phys pend_t pend_v")

#: Work memory of the tick loop: ``work`` the step's stage rows, ``implicit`` the
#: Rosenbrock-W step's memory (``solver.implicit_memory``), ``aux`` the right-hand
#: side's outputs, ``stats`` the step counters (int64), ``ytick``, ``ftick`` a state
#: and its derivative at a tick inside a step.
Buffers = namedtuple("Buffers", "work implicit aux stats ytick ftick")

#: What the tick loop records: ``out`` (n_t, 11) signals, ``states`` (n_t or 1, n_state).
Record = namedtuple("Record", "out states")

#: One tick's readings as the controller sees them: position ``x`` [m] and the gauge
#: pressures ``pa_g``, ``pb_g``, ``ps_g``, ``pt_g`` [Pa].
Reading = namedtuple("Reading", "x pa_g pb_g ps_g pt_g")

#: What a run's controller works to: the supply ``setting`` and the critical pressure
#: ``p_crit``, gauge [Pa]; ``recovery`` (bool) a recovery run; ``n_cycles`` (int) run
#: exactly this many cycles (0: the bench's stop rules).
Target = namedtuple("Target", "setting p_crit recovery n_cycles")

#: The controller's memory: ``cs`` its float slots (controller_kernel.CS_*) and
#: ``x_hist`` the watchdog's position ring buffer [m].
ControllerState = namedtuple("ControllerState", "cs x_hist")

#: The mass flows of the right-hand side's ports [kg/s] (physics.port_flows): supply
#: line to a ``q_sa``, a to the exhaust line ``q_ae``, exhaust line to the tank
#: ``q_et`` and to the silencer ``q_eo``, supply line to b ``q_sb``, b to ambient
#: ``q_bo``, the regulator's ``q_reg``, the main's ``q_main`` and the receiver's ``q_u``;
#: the exhaust line's pressure ``pe`` [Pa abs] and temperature ``te`` [K].
Flows = namedtuple("Flows", "q_sa q_ae q_et q_eo q_sb q_bo q_reg q_main q_u pe te")
