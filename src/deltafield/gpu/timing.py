"""GPU stage timing: GL timer queries, one per ``with timer(stage)`` block,
each block also a debug scope named after its stage (readable in RenderDoc or
apitrace).

moderngl cannot delete a query object (``Query`` has no ``release``), so a
new query per stage per frame leaks about 1 KiB of driver memory each, which a
long sequence adds up; the queries are pooled per context instead and reused
once read.
"""

from __future__ import annotations

from contextlib import contextmanager

from .context import shared_objects


def _free_queries(ctx) -> list:
    return shared_objects(ctx).setdefault("free_timer_queries", [])


class StageTimer:
    """Times named stages of one frame; a stage may be entered several times
    (once per light) and its blocks add up."""

    def __init__(self, ctx):
        self.ctx = ctx
        self._queries: list[tuple[str, object]] = []

    @contextmanager
    def __call__(self, name: str):
        free = _free_queries(self.ctx)
        query = free.pop() if free else self.ctx.query(time=True)
        self._queries.append((name, query))
        with self.ctx.debug_scope(name), query:
            yield

    def milliseconds(self, stages) -> dict[str, float]:
        """Milliseconds per stage of ``stages`` (0 for one never entered); waits
        for the queries' results. A stage not in ``stages`` is an error."""
        timings = dict.fromkeys(stages, 0.0)
        for name, query in self._queries:
            if name not in timings:
                raise KeyError(f"stage {name!r} is not one of {tuple(stages)}")
            timings[name] += query.elapsed / 1e6
        _free_queries(self.ctx).extend(query for _, query in self._queries)
        self._queries = []
        return timings
