"""Layer 5, the paper: its scenarios, equations, errata, closed forms and claims.

:mod:`.scenarios` (the parameters and initial-condition sets), :mod:`.equations` (labels,
numbers, citation), :mod:`.errata` (the errors and the readings taken), :mod:`.analysis`
(closed forms, Lemma 1, the proof's terms), :mod:`.claims` (the claims as measured verdicts)
and :mod:`.reference` (a plain numpy transcription of the closed loop, an oracle for the
tests and the benchmarks' baseline).
"""

__all__: list[str] = []
