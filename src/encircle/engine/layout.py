"""Layout of the packed arrays the compiled engine receives (one row per run).

Plain integer constants, imported by name (``from .layout import V, PHI``)."""

# per-agent state: [x, y, v, phi, zh, vh]  (zh, vh: speed-observer states)
X, Y, V, PHI, ZH, VH = range(6)
NSTATE = 6

# parameter vector of one run
(A1, A2, K1, K2, RANGE, SIGMA, VMIN, VMAX, MAXACC, MAXTURN, MODE, TS,
 OBS, OTAU, L1, L2, NOISE_PERIOD, TAB_H) = range(18)
NPAR = 18

# neighbour-acceleration modes (control.NEIGHBOUR_MODES order)
MODE_EXACT, MODE_PREVIOUS, MODE_TARGET = 0, 1, 2

# integrator statistics
ST_STEPS, ST_REJECTED, ST_FORCED, ST_RHS, ST_LIMITED = range(5)
NSTAT = 5

# disconnection event rows: [time, uav, connected (1) / lost (0)]
MAX_EVENTS = 512

__all__ = ["X", "Y", "V", "PHI", "ZH", "VH", "NSTATE", "A1", "A2", "K1", "K2", "RANGE", "SIGMA",
           "VMIN", "VMAX", "MAXACC", "MAXTURN", "MODE", "TS", "OBS", "OTAU", "L1", "L2",
           "NOISE_PERIOD", "TAB_H", "NPAR", "MODE_EXACT", "MODE_PREVIOUS", "MODE_TARGET",
           "ST_STEPS", "ST_REJECTED", "ST_FORCED", "ST_RHS", "ST_LIMITED", "NSTAT", "MAX_EVENTS"]
