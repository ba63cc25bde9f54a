"""Layout of the packed arrays the compiled engine receives (one row per run).

Plain integer constants, imported by name (``from .layout import V, PHI``). The parameter
slots are not listed here: they are derived from the parameter declarations
(:func:`encircle.model.parameters.engine_slots`), so a new engine parameter is declared once, on its
component. (The kernel cache is keyed by these sources too: :mod:`.cache`.)
"""

from encircle.model.registry import engine_slots

# per-agent state: [x, y, v, phi, zh, vh]  (zh, vh: speed-observer states)
X, Y, V, PHI, ZH, VH = range(6)
NSTATE = 6
#: columns of the plant (the observer rides apart under the adaptive method)
NPLANT = 4

#: parameter vector of one run: slot name -> index
SLOTS = engine_slots()
NPAR = len(SLOTS)
globals().update(SLOTS)  # RANGE, SIGMA, VMIN, VMAX, MAXACC, MAXTURN, MODE, TS, OTAU, ...

# neighbour-acceleration modes (laws.NEIGHBOUR_MODES order)
MODE_EXACT, MODE_PREVIOUS, MODE_TARGET, MODE_ROUNDS, MODE_CHEBYSHEV = 0, 1, 2, 3, 4

# integrator statistics (ST_CG ... ST_COARSE: the large-swarm path's CG products,
# neighbour-list rebuilds, the capacity its lists needed beyond their own (0 if none), and the
# rebuilds whose coarse preconditioner did not fit its room; ST_BOUND: the adaptive steps
# ended at a UAV's arrival on a speed bound, .speed_bound; ST_SHORT: the law evaluations of a
# rounds mode whose residual after the rounds exceeded rounds_tol, .rhs.rounds_residual;
# ST_TAIL: the adaptive steps that ended on the formation's exact tail, .formation_tail)
(ST_STEPS, ST_REJECTED, ST_FORCED, ST_RHS, ST_LIMITED, ST_CG, ST_REBUILDS, ST_OVERFLOW,
 ST_COARSE, ST_BOUND, ST_SHORT, ST_TAIL) = range(12)
NSTAT = 12

# disconnection event rows: [time, uav, connected (1) / lost (0)]
MAX_EVENTS = 512

__all__ = ["X", "Y", "V", "PHI", "ZH", "VH", "NSTATE", "NPLANT", "SLOTS", "NPAR",
           "MODE_EXACT", "MODE_PREVIOUS", "MODE_TARGET", "MODE_ROUNDS", "MODE_CHEBYSHEV", "ST_STEPS", "ST_REJECTED",
           "ST_FORCED", "ST_RHS", "ST_LIMITED", "ST_CG", "ST_REBUILDS", "ST_OVERFLOW", "ST_COARSE",
           "ST_BOUND", "ST_SHORT", "ST_TAIL",
           "NSTAT", "MAX_EVENTS", *SLOTS]
