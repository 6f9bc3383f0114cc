import gc
import weakref

from formation_env._gc import old_objects_frozen


class _Node:
    pass


def test_old_objects_frozen_freezes_inside_and_restores_on_exit():
    assert gc.get_freeze_count() == 0
    old = [object() for _ in range(10)]
    with old_objects_frozen():
        assert gc.get_freeze_count() > 0
        # garbage made inside is still collected
        a, b = _Node(), _Node()
        a.other, b.other = b, a
        gone = weakref.ref(a)
        del a, b
        gc.collect()
        assert gone() is None
        with old_objects_frozen():  # nested: leaves the outer freeze in place
            pass
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0
    assert len(old) == 10


def test_old_objects_frozen_leaves_a_callers_freeze_alone():
    gc.freeze()
    try:
        before = gc.get_freeze_count()
        with old_objects_frozen():
            pass
        assert gc.get_freeze_count() == before
    finally:
        gc.unfreeze()


def test_old_objects_frozen_unfreezes_when_the_block_raises():
    try:
        with old_objects_frozen():
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert gc.get_freeze_count() == 0
