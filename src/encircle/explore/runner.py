"""Validated tables -> results, one simulation at a time, with a small cache.

The web server answers requests on several threads; the compiled engine runs one batch at a
time here (a lock), and the last few results are kept by their table (canonical JSON) so that
an export, or toggling compare mode, does not simulate again.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

from ..config import canonical_json
from ..simulation import simulate_many

__all__ = ["Runner"]


class Runner:
    """Simulate validated scenario tables (batched, cached, serialised).

    Parameters
    ----------
    cache_size : int
        How many results to keep.
    """

    def __init__(self, cache_size: int = 16):
        self.cache_size = int(cache_size)
        self._cache: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self.last_seconds = 0.0
        self.simulations = 0

    def run(self, checked) -> list:
        """Results of ``checked`` (a list of :class:`~encircle.explore.settings.Checked`
        holding run specs), in order; runs with the same horizon and integrator go to the
        engine in one batch."""
        keys = [canonical_json(c.data) for c in checked]
        with self._lock:
            todo = [i for i, k in enumerate(keys) if k not in self._cache]
            t0 = time.perf_counter()
            groups: dict = {}
            for i in todo:
                kw = checked[i].spec.simulate_kwargs()
                groups.setdefault(canonical_json(kw), (kw, []))[1].append(i)
            for kw, idx in groups.values():
                res = simulate_many([checked[i].spec.scenario for i in idx], **kw)
                self.simulations += len(idx)
                for i, r in zip(idx, res):
                    self._cache[keys[i]] = r
            self.last_seconds = time.perf_counter() - t0 if todo else 0.0
            out = []
            for k in keys:
                self._cache.move_to_end(k)
                out.append(self._cache[k])
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
            return out
