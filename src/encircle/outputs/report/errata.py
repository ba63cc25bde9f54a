"""What the paper prints wrongly or leaves open, and what encircle does about it.

:data:`ERRATA` is the short summary that opens the report (one line each: what is printed,
what holds); :data:`READING_DECISIONS` is the table of every reading the project had to
choose, with the alternatives and how to select them. Equations are named by the paper's
number and LaTeX label (:func:`encircle.paper.scenarios.eq`). Numbers that are measured (the inverse
norm at the final square, for one) are filled in by the report from its own runs.
"""

from __future__ import annotations

from encircle.paper.scenarios import eq

__all__ = ["ERRATA", "READING_DECISIONS"]

#: (printed in the paper, what holds / what encircle uses); ``{inv_norm}`` is filled in
#: with the measured norm at the final square
ERRATA = (
    (f"The desired angles of {eq('eqn:obj')} are printed as ψᵢ = 2πi/3 for four UAVs.",
     "That puts uav4 on uav1's slot; encircle uses ψᵢ = 2πi/n, the spacing 2π/n that "
     "the same equation requires (Figure 2)."),
    (f"The proof bounds ‖[(Lₙ+Bₙ)⊗I₂]⁻¹‖ by 1 ({eq('eqn:normMat')}).",
     "False: the norm is 1/λ_min(Lₙ+Bₙ), {inv_norm} at the final square, and above 1 along "
     "every run (section 'The proof's key step')."),
    ("The proof claims finite-time convergence for every τ > −1/2.",
     "Only τ < 0 converges in finite time; τ = 0 converges exponentially and τ > 0 "
     "asymptotically (Figures 3 and 6-10)."),
    (f"The observer's coordinates ({eq('eqn:stateTrnsfmEstm')}) and its injection "
     f"({eq('eqn:nonlnrObs')}) are garbled.",
     "z = x cos φ + y sin φ, with the measurable error z − ẑ as injection, makes the speed "
     "a double-integrator state exactly (Figure 5)."),
    (f"The worked 1-D example ({eq('eqn:solnExmp1D')}) uses k1 = −0.3, k2 = 0.3.",
     "Its origin is then unstable: the state leaves it once reached. k1 = 0.3, k2 = 0.9 "
     "gives the same solution and is stable (Figure 3c)."),
    (f"The residual of the proof ({eq('eqn:errDynmFin')}) is called negligible.",
     "Measured, it is not negligible against the homogeneous part in several runs "
     "(Figure P1)."),
)

#: (topic, the decision encircle uses, the alternatives and how to select them)
READING_DECISIONS = (
    ("Desired angles",
     f"ψᵢ = 2πi/n (ψᵢ₊₁ − ψᵢ = 2π/n, as {eq('eqn:obj')} requires).",
     "The printed ψᵢ = 2πi/3 puts uav4 on uav1's slot (Figure 2b). Any angles: "
     "formation.angles = [...] or formation.offsets = [[x, y], ...]."),
    ("Target manoeuvre",
     "Cartesian reading: the input [0, 0.5 sin(2πt/50)] is an acceleration [a_x, a_y] from "
     "the velocity [10, 0] m/s: a wavy path.",
     "Unicycle reading, target.reading = \"unicycle\": the input is [v′, φ′] and the path "
     "loops (Figures U1, U2 and their own verdicts). Other targets: target.kind = "
     "constant_velocity | circle | waypoints | recorded."),
    ("Neighbours' accelerations p̈ⱼ",
     "Solve the algebraic loop exactly: [(Lₙ+Bₙ)⊗I₂] p̈_f = (bₙ⊗I₂) p̈ₜ + r, the closed loop "
     "the proof analyses (controller.neighbour_accel = \"exact\").",
     "\"previous\": neighbours' accelerations from the previous control sample "
     "(decentralised); \"target\": only the target's acceleration is fed forward."),
    ("Target as a neighbour",
     "The target is node n+1 of the graph, a neighbour only within the range R.",
     "-"),
    ("Speed observer",
     "z = x cos φ + y sin φ, w = (y cos φ − x sin φ) φ′ give ż = v + w, v̇ = u₁; the "
     "injection is driven by the measurable error z − ẑ; u₁ is the applied (saturated) v′.",
     f"The printed {eq('eqn:stateTrnsfmEstm')} and {eq('eqn:nonlnrObs')} cannot be used as "
     "printed. The linear observer (observer = \"linear\") is the baseline of Figures 4 "
     "and 5."),
    ("Gains of the worked 1-D example",
     "k1 = 0.3, k2 = 0.9 (k2 − k1 = 1 + τ, signed powers): the printed solution, "
     "finite-time stable. Figure 3 (a, b) uses k1 = 0.3, k2 = k1 + 1 + τ.",
     "The printed k1 = -0.3, k2 = 0.3 (shown in Figure 3c, labelled) has the same special "
     "solution but an unstable origin."),
    ("Errors in the proof",
     "bₙ is the vector of target weights [a₁ₜ, ..., aₙₜ]; the ξ₂ terms use α₂.",
     f"The bound of {eq('eqn:normMat')} is false (measured in 'The proof's key step'). "
     "Finite time holds only for τ < 0."),
    ("Speed bounds",
     "Saturate the speed: v′ = 0 at a bound when pushing outwards; the time spent on a "
     "bound is reported (time_on_bound).",
     "Actuator limits on v′ and φ′: uav.max_accel, uav.max_turn_rate."),
    ("Discontinuous weights",
     f"aᵢⱼ jumps from e^(−σ) to 0 at rᵢⱼ = R, as printed in {eq('eqn:adj')}; the inputs "
     "jump when links switch.",
     "-"),
)
