"""The paper's errata and the reading decisions encircle takes, as data.

Where the paper is wrong, garbled or silent, encircle picks a reading and says so: each
:class:`Decision` states what the paper prints, why it cannot be taken literally (or what it
leaves open), the reading used by default, and every alternative with the Python call and
the scenario-file key that selects it. The documentation's errata page and the report are
rendered from :data:`DECISIONS`; code comments cite them as "reading decision N".

Text fields are short Markdown: inline code in backticks, no other markup.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from encircle.paper.equations import cite
from encircle.errors import ValidationError

__all__ = ["Option", "Decision", "DECISIONS", "decision"]


@dataclass(frozen=True)
class Option:
    """One way of reading the paper at a decision point.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"cartesian"``.
    what : str
        What it means and what it does to a run.
    api : str
        How to select it from Python (empty: not selectable).
    file : str
        How to select it in a scenario file (empty: not available in files).
    default : bool
        Whether this is what encircle does unless told otherwise.
    """

    name: str
    what: str
    api: str = ""
    file: str = ""
    default: bool = False


@dataclass(frozen=True)
class Decision:
    """An erratum of the paper, or a gap in it, and how encircle reads it.

    Attributes
    ----------
    number : int
        Stable number, cited in the code as "reading decision N".
    key : str
        Stable short name (also the documentation anchor ``decision-<key>``).
    title : str
        One line.
    equations : tuple of str
        Labels of the paper's equations concerned (see :mod:`encircle.paper.equations`).
    paper : str
        What the paper prints or says.
    problem : str
        Why it cannot be used as printed, or what it leaves open.
    decision : str
        The reading encircle takes by default.
    options : tuple of Option
        The default reading and its alternatives.
    """

    number: int
    key: str
    title: str
    equations: tuple
    paper: str
    problem: str
    decision: str
    options: tuple = field(default_factory=tuple)

    @property
    def default(self) -> Option | None:
        """The option encircle uses unless told otherwise (None if the decision has no switch)."""
        return next((o for o in self.options if o.default), None)

    @property
    def where(self) -> str:
        """The equations concerned, as numbers and labels: ``"Eq. (14) (eqn:controllerCJ)"``."""
        return "; ".join(cite(label) for label in self.equations)


DECISIONS: tuple[Decision, ...] = (
    Decision(
        1, "angles", "Desired angles of the formation", ("eqn:obj",),
        paper="The simulation section lists the desired angle of UAV `i` as `psi_i = 2 pi i / 3` "
              "for four UAVs, while the objective requires `psi_(i+1) - psi_i = 2 pi / n`.",
        problem="With `2 pi i / 3` and four UAVs, UAV 4 gets angle `8 pi / 3`, the same slot as "
                "UAV 1 (`2 pi / 3` plus a full turn): two UAVs would be asked to occupy one "
                "point, and the polygon of the objective is never formed.",
        decision="Use `psi_i = 2 pi i / n` for `i = 1..n`, the regular polygon the objective "
                 "describes; any other angles or offsets can be given explicitly.",
        options=(
            Option("regular", "`psi_i = 2 pi i / n`: a regular n-gon of radius `delta`.",
                   "`Formation(n, delta=100.0)` or `Formation.regular(n, delta)`",
                   "`[formation]` with `delta` only", default=True),
            Option("angles", "Any desired angles, one per UAV; `2 pi i / 3` reproduces the "
                   "printed list (UAVs 1 and 4 then share a slot).",
                   "`Formation(n, delta, angles=[...])`", "`[formation] angles = [...]`"),
            Option("offsets", "Any desired offsets `P_i` from the target, not only polygons.",
                   "`Formation(n, offsets=[[x, y], ...])`",
                   "`[formation] offsets = [[x, y], ...]`"),
        ),
    ),
    Decision(
        2, "manoeuvre", "The target's manoeuvre", (),
        paper="The target starts at the origin with speed 10 m/s and heading 0 and \"manoeuvres "
              "in a sinusoidal path with acceleration input `[0, 0.5 sin(2 pi t / 50)]`\".",
        problem="The input can be read two ways. As a Cartesian acceleration `[a_x, a_y]` it "
                "gives `x = 10 t`, `y = 3.98 t - 31.7 sin(2 pi t / 50)`: a wavy path, as the "
                "text says. As the unicycle input `[v', phi']` the heading swings through "
                "456 degrees and the path loops twice every 50 s: not a sinusoidal path.",
        decision="Read it as a Cartesian acceleration. The unicycle reading is kept as a named "
                 "alternative, and other target motions are available.",
        options=(
            Option("cartesian", "Acceleration `[a_x, a_y] = [0, 0.5 sin(2 pi t / 50)]`, "
                   "initial velocity `[10, 0]`: a wavy path drifting at about 21.7 degrees.",
                   "`targets.PaperManeuver(\"cartesian\")` (what `paper_scenario` uses)",
                   "`[target] kind = \"paper\"`, `reading = \"cartesian\"`", default=True),
            Option("unicycle", "The same numbers as the target's `[v', phi']`: constant "
                   "speed, heading `A / w (1 - cos w t)`, a looping path.",
                   "`targets.PaperManeuver(\"unicycle\")` or "
                   "`paper_scenario(\"A\", target=targets.PaperManeuver(\"unicycle\"))`",
                   "`[target] kind = \"paper\"`, `reading = \"unicycle\"`"),
            Option("other motions", "Constant velocity, a circle, waypoints, a recorded "
                   "trajectory, or any Python function of time.",
                   "`targets.ConstantVelocity`, `Circle`, `Waypoints`, `Recorded`, `FromCallable`",
                   "`[target] kind = \"constant_velocity\" | \"circle\" | \"waypoints\" | "
                   "\"recorded\"`"),
        ),
    ),
    Decision(
        3, "neighbour-accel", "Neighbours' accelerations: an algebraic loop",
        ("eqn:controllerCJ", "eqn:fullErrDEq"),
        paper="Each UAV's input contains its neighbours' accelerations `p''_j`.",
        problem="A neighbour's acceleration depends on that neighbour's input, which contains "
                "this UAV's acceleration: the inputs are defined by each other, and the paper "
                "does not say how the loop is closed. Stacked over the UAVs it is the linear "
                "system `[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + r(p, p')`, which has "
                "a unique solution exactly when every group of UAVs has a path to the target "
                "(the spanning-tree condition of Theorem 1).",
        decision="Solve the stacked system exactly at every evaluation: this is the closed loop "
                 "the proof analyses. A group of UAVs with no path to the target (the system "
                 "is then singular for it) holds speed and heading until it reconnects, and "
                 "the result records each loss and regain.",
        options=(
            Option("exact", "Simultaneous solve of the stacked linear system.",
                   "`Controller(neighbour_accel=\"exact\")`",
                   "`[controller] neighbour_accel = \"exact\"`", default=True),
            Option("previous", "Each UAV uses its neighbours' accelerations from the previous "
                   "control sample: decentralised and realisable (one Jacobi sweep per step).",
                   "`Controller(neighbour_accel=\"previous\")`",
                   "`[controller] neighbour_accel = \"previous\"`"),
            Option("target", "Only the target's acceleration is fed forward; UAV neighbours' "
                   "accelerations count as zero.",
                   "`Controller(neighbour_accel=\"target\")`",
                   "`[controller] neighbour_accel = \"target\"`"),
            Option("rounds", "m rounds of neighbour-to-neighbour messages (Jacobi sweeps) per "
                   "control update, from the previous sample's accelerations: decentralised, "
                   "m = 1 is \"previous\", and it tends to \"exact\" as m grows.",
                   "`Controller(neighbour_accel=\"rounds\", rounds=8)`",
                   "`[controller] neighbour_accel = \"rounds\"`, `rounds = 8`"),
            Option("chebyshev", "m rounds of the same neighbour messages combined by Chebyshev "
                   "semi-iteration (Golub & Varga) with a bound rho on the spectral radius of "
                   "D^-1 A (rho_bound; omitted: that of the planned formation): about the "
                   "graph's diameter in rounds where Jacobi needs its square.",
                   "`Controller(neighbour_accel=\"chebyshev\", rounds=8)`",
                   "`[controller] neighbour_accel = \"chebyshev\"`, `rounds = 8`"),
        ),
    ),
    Decision(
        4, "target-neighbour", "The target is a neighbour only within range",
        ("eqn:nghbor", "eqn:adj"),
        paper="The target is agent `n+1` of the graph; the problem statement says the UAVs use "
              "complete target information.",
        problem="\"Complete target information\" could mean every UAV always hears the target. "
                "The graph definition says a link exists only within range `R`.",
        decision="The target is node `n+1` of the same range-limited graph: a UAV uses the "
                 "target's state only while the target is within `R` (with weight "
                 "`exp(-sigma r / R)`). An always-heard target is the option "
                 "`target_link = \"broadcast\"`; a larger `R` instead widens every link, "
                 "the target's included.",
        options=(
            Option("within range", "The target is a neighbour of UAV `i` only when "
                   "`|p_i - p_t| <= R`.", "`Graph(R=300.0, sigma=10.0)`",
                   "`[graph] R = 300.0`", default=True),
            Option("broadcast", "Every UAV always hears the target: within `R` with the "
                   "weight `exp(-sigma r / R)`, beyond it with `exp(-sigma)` (that of a link "
                   "at `r = R`). Every UAV is then rooted, so Theorem 1's spanning-tree "
                   "condition always holds, at the price of a link the range model does not "
                   "have.", "`Graph(R=300.0, sigma=10.0, target_link=\"broadcast\")`",
                   "`[graph] target_link = \"broadcast\"`"),
        ),
    ),
    Decision(
        5, "observer", "The speed observer's equations", ("eqn:stateTrnsfmEstm", "eqn:nonlnrObs"),
        paper="The observer's coordinates are printed as `z = x cos phi + y cos phi`, "
              "`w = y cos phi - x sin phi u[2]`, and the observer as `zh' = vh + w + sig(e)^(3/5)`, "
              "`wh' = u[1] + sig(e)^(1/5)` with `e = v - vh`.",
        problem="`y cos phi` should be `y sin phi`; only the second term of `w` is multiplied by "
                "the turn rate; the second equation estimates `v`, not `w`; and the injection "
                "uses `e = v - vh`, which needs the unknown speed `v`, so the observer could "
                "not run on measurements.",
        decision="Use the corrected coordinates `z = x cos phi + y sin phi`, "
                 "`w = (y cos phi - x sin phi) phi'`, for which exactly `z' = v + w` and "
                 "`v' = u[1]`: `(z, v)` is a double integrator with measured `z` and known `w`. "
                 "The observer is `zh' = vh + w + l1 sig(z - zh)^(1 + tau_o)`, "
                 "`vh' = u[1] + l2 sig(z - zh)^(1 + 2 tau_o)`, driven by the measurable error "
                 "`z - zh`. `tau_o = -2/5` gives the printed powers 3/5 and 1/5 (a homogeneous "
                 "finite-time observer); `u[1]` is the applied `v'`, after speed saturation.",
        options=(
            Option("fractional", "`tau_o = -2/5`, unit gains: the paper's powers 3/5 and 1/5.",
                   "`Scenario(..., observer=\"fractional\")` or `Observer.fractional()`",
                   "`observer = \"fractional\"`", default=True),
            Option("linear", "`tau_o = 0`: the linear (Luenberger) baseline of the example.",
                   "`observer=\"linear\"` or `Observer.linear()`", "`observer = \"linear\"`"),
            Option("any degree", "Any `tau_o` in `(-0.5, 0]` and gains `l1`, `l2 > 0`.",
                   "`Observer(tau_o, l1, l2)`",
                   "`[observer] tau_o = -0.3`, `l1 = 2.0`, `l2 = 1.0`"),
            Option("none", "No observer (the default of a scenario: the controller uses the "
                   "true state either way).", "`observer=None`", "`observer = \"none\"`"),
        ),
    ),
    Decision(
        6, "gains-1d", "Gains of the worked one-dimensional example",
        ("eqn:consRel1D", "eqn:solnExmp1D"),
        paper="The example takes `tau = -2/5`, start `(1, -1)`, and gains `k1 = -0.3`, "
              "`k2 = 0.3`, chosen from a gain relation containing the term `(-1)^(-(1+2 tau)/(1+tau))`.",
        problem="A negative `k1` makes the origin unstable, so a simulation leaves the special "
                "solution as soon as rounding perturbs it. The term `(-1)` to a fractional power "
                "is not defined; with the signed power `sig(x)^a = sign(x)|x|^a` used everywhere "
                "else it is `-1`, and the relation becomes `k2 - k1 = 1 + tau` for every `tau`.",
        decision="Use `k1 = 0.3`, `k2 = 0.9`: the same relation, positive gains, the same exact "
                 "solution `x1 = (1 - 0.4 t)^(5/2)`, and finite-time stable. The paper's gains are "
                 "kept and labelled as such.",
        options=(
            Option("project", "`k1 = 0.3`, `k2 = 0.9`: stable, follows the special solution.",
                   "`analysis.GAIN_READINGS_1D[\"project\"]`; `analysis.simulate_1d(-0.4, 0.3, 0.9)`",
                   default=True),
            Option("paper", "`k1 = -0.3`, `k2 = 0.3`: the printed gains; unstable origin.",
                   "`analysis.GAIN_READINGS_1D[\"paper\"]`; `analysis.simulate_1d(-0.4, -0.3, 0.3)`"),
            Option("any", "Gains for any `tau` and `k1` that satisfy the relation.",
                   "`analysis.gains_1d(tau, k1)`"),
        ),
    ),
    Decision(
        7, "proof", "Errors in the convergence proof",
        ("eqn:LaplSep", "eqn:errDynmPre", "eqn:normMat", "ineq:Lypv"),
        paper="The proof of Theorem 1 defines `b_n = [a_12, a_13, ..., a_1n]`, writes the "
              "residual `xi_2` with the power `alpha1`, bounds `||[(L_n + B_n) kron I2]^-1||` "
              "by 1, and calls the controller finite-time for every `tau > -1/2`.",
        problem="`b_n` must hold the UAV-target weights `[a_1t, ..., a_nt]`; `xi_2` comes from "
                "the velocity terms, whose power is `alpha2`; the norm of the inverse is "
                "`1 / lambda_min(L_n + B_n)`, about 28 at the paper's final square, not at most 1; "
                "and the law is finite-time only for `tau < 0` (exponential at `tau = 0`, "
                "asymptotic for `tau > 0`).",
        decision="These are errors of the proof, not of the model, so nothing in a run depends "
                 "on them. encircle computes the proof's terms with the corrections "
                 "(UAV-target weights, `alpha2` in `xi_2`) and reports the true norm along a run.",
        options=(
            Option("corrected terms", "The proof's terms along a run, with the true norm of "
                   "the inverse.", "`analysis.proof_terms(...)`, `analysis.proof_terms_series(...)`",
                   default=True),
        ),
    ),
    Decision(
        8, "saturation", "Speed bounds and input size", ("eqn:model", "eqn:controllerCJ"),
        paper="The UAVs' speeds are bounded, `5 <= v <= 25` m/s, which keeps `M_i` invertible.",
        problem="The controller does not respect the bounds and asks for large inputs (a peak "
                "`|v'|` of order 100 m/s^2 at `tau = -0.1`); the paper does not say what "
                "happens at a bound.",
        decision="Saturate the speed: at a bound, a `v'` that pushes outward is set to 0; report "
                 "how long each UAV spent on a bound (`time_on_bound`, `max_time_on_bound`). "
                 "Limits on `|v'|` and `|phi'|` are optional and off by default.",
        options=(
            Option("speed saturation", "`v' = 0` at a bound when pushing out; no limit on "
                   "the inputs otherwise.", "`UAVModel(v_min=5.0, v_max=25.0)`",
                   "`[uav] v_min = 5.0`, `v_max = 25.0`", default=True),
            Option("actuator limits", "Also clip `|v'|` and `|phi'|` (applied before the "
                   "speed bound).", "`UAVModel(max_accel=20.0, max_turn_rate=1.0)`",
                   "`[uav] max_accel = 20.0`, `max_turn_rate = 1.0`"),
        ),
    ),
    Decision(
        9, "weight-jump", "The edge weight jumps at the range", ("eqn:adj",),
        paper="`a_ij = exp(-sigma r_ij / R)` for `r_ij <= R`, else 0.",
        problem="At `r = R` the weight falls from `exp(-sigma)` to 0: the inputs jump when a "
                "link appears or disappears. With `sigma = 10` the jump is `4.5e-5`, small "
                "but not zero.",
        decision="Keep the printed weight, with no smoothing. The adaptive integrator's error "
                 "control shortens its steps across a jump; fixed-step RK4 steps over it. "
                 "`lambda_2(t)` shows each switch.",
        options=(
            Option("printed", "The printed weight, discontinuous at `R`.",
                   "`Graph(R, sigma)`", "`[graph] R`, `sigma`", default=True),
            Option("unit weights", "`sigma = 0`: every link in range has weight 1 (a larger "
                   "jump, the plain disc graph).", "`Graph(R, sigma=0.0)`", "`[graph] sigma = 0.0`"),
        ),
    ),
    Decision(
        10, "observer-origin", "The observer's output depends on the map's origin",
        ("eqn:stateTrnsfmEstm", "eqn:nonlnrObs"),
        paper="The observer measures `z = x cos phi + y sin phi` (decision 5's corrected "
              "form), `x, y` the UAV's position in the map's coordinates, and takes "
              "`w = (y cos phi - x sin phi) phi'` as known.",
        problem="`z` is the position projected on the heading, measured from the map's origin, "
                "which nothing physical singles out. A heading error `d` moves `z` by about "
                "`d (y cos phi - x sin phi)`: the heading noise enters multiplied by the "
                "UAV's distance from the origin, and so does the speed estimate's error. On "
                "set A (`tau = -0.1`, 150 s, errors from 20 s) with the fractional observer and "
                "a heading noise of 0.01 rad at 5 Hz (seed 1), the RMS speed error is "
                "0.416 m/s as placed (about 100 m from the origin) and 1.97 m/s with the whole "
                "scenario (UAVs and target) moved 20 km along the diagonal. Without noise the "
                "integrator's error on `z - zh` grows with the distance too, which raises the "
                "fractional observer's chatter floor.",
        decision="Keep the paper's frame by default (runs unchanged), and offer a local "
                 "frame: each UAV measures `z` from an origin it re-centres on its own measured "
                 "position at every step, `zh` shifted by the same amount, so the output error "
                 "`z - zh` is unchanged by a re-centring and the heading noise is multiplied "
                 "by at most the distance flown within a step. Without noise it is the same "
                 "observer; with noise it gives the same errors at any coordinates (0.00101 m/s "
                 "on the run above, at 0 and at 20 km). Position noise enters both frames "
                 "alike.",
        options=(
            Option("paper", "`z` from the map's origin, as printed.",
                   "`Observer.fractional()` (`frame=\"paper\"`)", "`[observer] frame = \"paper\"`",
                   default=True),
            Option("local", "`z` from each UAV's origin, re-centred on its measured position "
                   "at every step.", "`Observer.fractional(frame=\"local\")`",
                   "`[observer] frame = \"local\"`"),
        ),
    ),
)


def decision(key: int | str) -> Decision:
    """The :class:`Decision` with this number (``3``) or key (``"neighbour-accel"``).

    Raises
    ------
    ValidationError
        Field ``"decision"``, for a number or key that does not exist.
    """
    for d in DECISIONS:
        if key == d.number or key == d.key:
            return d
    raise ValidationError("decision", key, f"a number 1..{len(DECISIONS)} or one of "
                          + ", ".join(repr(d.key) for d in DECISIONS))
