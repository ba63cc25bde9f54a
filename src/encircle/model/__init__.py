"""Layer 2, the model: what a scenario is made of, validated where it is declared.

The parameter declaration (:mod:`.parameters`), the size bounds (:mod:`.limits`), the UAV
model (:mod:`.dynamics`), the graph, the formation, the targets, the observers, the control
laws (:mod:`.laws`), the real conditions (:mod:`.comm`, :mod:`.sensing`, :mod:`.wind`,
:mod:`.faults`), the integrator settings (:mod:`.integrator`), the registries built above
them (:mod:`.registry`) and the :class:`~.scenario.Scenario` that holds one of each.
Imports only :mod:`encircle.numerics` below it.
"""

__all__: list[str] = []
