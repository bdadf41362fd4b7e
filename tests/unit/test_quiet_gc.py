"""vehicle_agent.quiet_gc.settle: what set-up built is frozen, garbage it left is collected first."""
import gc
import weakref

from vehicle_agent.quiet_gc import YOUNG, settle


class _Node:
    pass


def test_settle_freezes_the_heap_after_collecting_setup_garbage():
    before = gc.get_threshold()
    kept = _Node()
    cycle = _Node()
    cycle.me = cycle                      # garbage only the cyclic collector can free
    gone = weakref.ref(cycle)
    del cycle
    try:
        settle()
        assert gone() is None             # collected before the freeze, not kept forever
        assert gc.get_freeze_count() > 0
        assert gc.get_threshold()[0] == YOUNG
        assert gc.get_threshold()[1:] == before[1:]
        assert not gc.is_finalized(kept)
    finally:
        gc.unfreeze()
        gc.set_threshold(*before)
