"""Layer 9, studies: parameter sweeps (:mod:`.sweep`), tuning (:mod:`.tune`) and robustness
studies (:mod:`.robustness`), each resumable."""

__all__: list[str] = []
