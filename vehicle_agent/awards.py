"""The awards an agent's uploads carry: which awarded work each running upload is for, and which one
the FSM waits for (its state accepting).

Why apart from the agent: an upload can outlast the FSM's insert timeout (the FSM refused the award
and queued the work's removal), or end after the FSM was rebuilt from a new mission; then the mission
must be made to hold the work exactly when the FSM owns it. That rule is this module's one concern.

    awards = Awards(uav)
    awards.note(fsm_output)                        # every FSM output, as it goes out
    awards.waited(req_id, fsm)                     # True: hand WorkInserted to the FSM
    awards.reconcile(req_id, ok, fsm, pending)     # else: a RemoveWork to queue, or None
"""
from __future__ import annotations

import logging
from typing import Any

from swarmlink.collab.messages import Transition
from swarmlink.collab.table import Event, State
from swarmlink.collab.values import InsertReason, InsertWork, RemoveReason, RemoveWork

log = logging.getLogger("vehicle_agent")


class Awards:
    def __init__(self, uav: int):
        self.uav = uav
        self.works: dict[str, InsertWork] = {}   # req_id -> the awarded work its upload carries
        self.accepting = ""                       # the award the FSM waits for (its state accepting)
        self.reconciled = 0                       # uploads that ended after the FSM gave up on them

    def note(self, out: list) -> None:
        """The FSM's output: awarded works and the transitions in and out of accepting."""
        for m in out:
            if isinstance(m, InsertWork) and m.reason == InsertReason.AWARD:
                self.works[m.req_id] = m
            if isinstance(m, Transition):
                if m.event == Event.AWARDED:
                    self.accepting = m.req_id
                elif m.source == State.ACCEPTING:
                    self.accepting = ""

    def waited(self, req_id: str, fsm: Any) -> bool:
        """The upload for `req_id` ended: True when the FSM still waits for it (WorkInserted goes to it)."""
        if fsm is not None and fsm.state is State.ACCEPTING and self.accepting == req_id:
            self.works.pop(req_id, None)
            return True
        return False

    def reconcile(self, req_id: str, ok: bool, fsm: Any, pending: list) -> RemoveWork | None:
        """An upload the FSM no longer waits for: uploaded but not owned, the work is taken out again
        (unless its removal is queued already, in `pending`); not uploaded: nothing to undo."""
        work = self.works.pop(req_id, None)
        self.reconciled += 1
        if not ok or work is None:
            log.info("agent %s: upload for %s ended (%s) after the FSM gave up on it", self.uav, req_id,
                     "ok" if ok else "failed")
            return None
        o = fsm.owned.get(work.target) if fsm is not None else None
        if o is not None and o.epoch >= work.epoch:
            return None                             # the FSM holds it (rebuilt from this very mission)
        if any(isinstance(a, RemoveWork) and a.target == work.target for a in pending):
            log.info("agent %s: target %s uploaded for %s after its insert timeout; its removal follows",
                     self.uav, work.target, req_id)
            return None
        log.info("agent %s: target %s uploaded for %s but not owned: taking it out again", self.uav,
                 work.target, req_id)
        return RemoveWork(work.target, work.activities, RemoveReason.INSERT_FAILED)
