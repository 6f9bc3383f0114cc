"""The cyclic garbage collector kept off the objects that are alive anyway.

A process that has imported torch, stable-baselines3 and matplotlib holds about a million
objects the collector tracks; every full collection walks all of them (0.1-0.3 s each on a
2-core host), and drawing a figure or loading a model triggers several. Inside
:func:`old_objects_frozen` the objects alive on entry are moved out of the collector's view
(``gc.freeze``) and put back on exit (``gc.unfreeze``): garbage made inside is collected as
usual, nothing alive is freed or kept longer, and no number a benchmark reports depends on it.
"""

from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def old_objects_frozen():
    """Run the block with the objects alive on entry left out of the collections (see the
    module docs). Nested blocks, and blocks entered while someone else's objects are frozen,
    leave the freezing as they found it."""
    if gc.get_freeze_count():  # already frozen (an outer block, or the caller's own freeze)
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
