"""groundstation.fleet.adds: which path an added target takes, what the operator is told (once), and what
the run records - TargetAdds on the real run state with a scripted re-plan, a fake bus and fake clocks."""
from __future__ import annotations

from types import SimpleNamespace

from groundstation.fleet.adds import REPLY_WITHIN, TargetAdds
from groundstation.fleet.missionops import MissionOps
from groundstation.fleet.offer import GCS
from groundstation.fleet.replan import Placement, Updates
from groundstation.fleet.state import Targets, Vehicle, Vehicles
from groundstation.fleet.track import Tracker
from swarmlink.collab.messages import Claims, HelpAck, HelpAward, HelpOffer, HelpRequest, TargetDone
from runlog import RunLog


class FakeBus:
    def __init__(self):
        self.sent = []

    def publish(self, key, msg, droppable=False):
        self.sent.append((key, msg))
        return True

    def of(self, cls):
        return [m for _, m in self.sent if isinstance(m, cls)]


class Clock:
    def __init__(self):
        self.t = 10.0

    def now(self):
        return self.t


class ScriptedPlacer:
    """The Placer's interface with a scripted answer: where the re-plan puts a target and whether it is late."""

    def __init__(self, finish, late):
        self.script = (finish, late)
        self.replans, self.applied = [], []

    def flying(self):
        return [1, 2]

    def propose(self, targets):
        t = targets[0]
        fin, late = self.script
        return Updates(placed={t.target: Placement(t.target, 2, 0, fin, late, max(0.0, fin - t.deadline))}), "insertion"

    def apply(self, upd, targets, how):
        self.applied.append([t.target for t in targets])
        return {}

    def place(self, targets):
        self.replans.append(targets)
        fin, late = self.script
        return {"placed": {t.target: (2, fin, late) for t in targets}, "unplaced": [], "how": "insertion"}


class Fleet:
    """A TargetAdds wired to real run state (targets, vehicles with their trackers, mission ops), a scripted
    placer, a fake bus and fake clocks."""

    def __init__(self, finish=30.0, late=False, collab=True, bus=True):
        self.targets = Targets({1: 100.0}, {1: (0.0, 0.0, 30.0)}, next_id=2)
        self.vehicles = Vehicles({u: Vehicle(u, None, Tracker(u, None, (1.0, 1.0, 1.0), self.targets.deadlines))
                                  for u in (1, 2)})
        self.clock, self.log, self.w = Clock(), RunLog(), 0.0
        self.missions = MissionOps(self.vehicles, None, (0.0, 0.0, 0.0), self.log, self.clock, self.wall)
        self.placer = ScriptedPlacer(finish, late)
        self.bus = FakeBus() if bus else None
        scenario = SimpleNamespace(obstacles=(), mission=SimpleNamespace(name="m"))
        self.adds = TargetAdds(scenario, self.targets, self.vehicles, self.placer, self.missions, self.log,
                               self.clock, bus=self.bus, collab=collab, speed=1.0, wall=self.wall)
        self.replies = []
        self.replans, self.applied = self.placer.replans, self.placer.applied

    def wall(self):
        return self.w

    @property
    def t(self):
        return self.clock.t

    @t.setter
    def t(self, value):
        self.clock.t = value

    def reply(self, ok, text):
        self.replies.append((ok, text))

    def add(self, rid="r1", deadline=40.0):
        self.adds.add_target(rid, {"position": [60, 40, 30], "deadline": deadline}, self.reply)

    def award_to_uav1(self):
        """Add a target whose re-plan is late; UAV 1 offers to end it at 25 s and is awarded it at t=11."""
        self.add()
        req = self.bus.of(HelpRequest)[0]
        self.adds.feed(HelpOffer(req.req_id, 1, GCS, 2, 25.0, 4.0, 3.0, 10.1))
        self.t = 11.0
        self.adds.poll()
        return req

    def paths(self):
        return [f["path"] for k, f in self.log.events if k == "target_added"]


def test_replan_that_keeps_the_deadline_is_applied_at_once_no_offer():
    f = Fleet(finish=30.0, late=False)
    f.add()
    assert f.applied == [[2]] and f.bus.sent == [] and f.paths() == ["replan"]
    assert f.replies == [(True, "target 2 -> UAV 2, predicted end 30.0 s, deadline 40 s (by re-plan (insertion))")]


def test_late_replan_without_collaboration_is_applied_and_says_so():
    f = Fleet(finish=70.0, late=True, collab=False)
    f.add()
    assert f.applied == [[2]] and f.paths() == ["replan_late"] and "(cannot be met)" in f.replies[0][1]


def test_bad_input_is_refused_with_a_reason():
    f = Fleet()
    f.adds.add_target("x", {"position": [1, 2], "deadline": 5}, f.reply)
    f.adds.add_target("y", {"position": [1, 2, 3], "deadline": float("nan")}, f.reply)
    assert [ok for ok, _ in f.replies] == [False, False] and "position [x, y, z]" in f.replies[0][1]


def test_late_replan_is_offered_and_the_helper_takes_it():
    f = Fleet(finish=70.0, late=True)
    f.adds.feed(Claims(uav=1, owned=((1, 0),), time=9.0))
    f.add()
    [req] = f.bus.of(HelpRequest)
    assert req.requester == GCS and req.target == 2 and f.replies == [] and f.applied == []
    f.add()                                              # the operator's resend: ignored while it is open
    assert len(f.bus.of(HelpRequest)) == 1 and f.targets.next_id == 3
    f.adds.feed(HelpOffer(req.req_id, 1, GCS, 2, 25.0, 4.0, 3.0, 10.1))
    f.t = 11.0
    f.adds.poll()
    aw = f.bus.of(HelpAward)[0]                          # (resent until answered)
    assert aw.helper == 1 and aw.epoch == 2 and {a.req_id for a in f.bus.of(HelpAward)} == {req.req_id}
    f.adds.feed(HelpAck(aw.req_id, 1, GCS, 2, 2, True, 11.2))
    assert f.paths() == ["offered", "offer"] and f.targets.epochs[2] == 2 and f.missions.wants_download(1)
    assert f.replies == [(True, f"target 2 -> UAV 1, predicted end 25.0 s, deadline 40 s (by swarm offer; request "
                                f"{req.req_id}, the re-plan would end it at 70.0 s)")]
    assert f.replans == [] and f.applied == []
    f.targets.done[2] = {"uav": 1}
    f.adds.feed(TargetDone(uav=1, target=2, epoch=2, late=False, time=30.0))
    assert f.adds.open == {} and f.adds.pending == {}


def test_no_offer_falls_back_to_the_replan_above_the_offers_epoch():
    f = Fleet(finish=70.0, late=True)
    f.add()
    for k in range(1, 30):
        f.t = 10.0 + 0.1 * k
        f.adds.poll()
    [nt] = f.replans[0]
    assert nt.target == 2 and nt.epoch >= 2 and f.paths() == ["offered", "replan_fallback"]
    ok, text = f.replies[0]
    assert ok and "by re-plan after the swarm offer" in text and "(cannot be met)" in text and len(f.replies) == 1


def test_an_open_offer_answers_the_operator_before_the_cli_gives_up():
    f = Fleet(finish=70.0, late=True)
    f.add()
    req = f.bus.of(HelpRequest)[0]
    f.adds.feed(HelpOffer(req.req_id, 1, GCS, 2, 25.0, 4.0, 3.0, 10.1))
    f.t, f.w = 11.0, 0.5
    f.adds.poll()                                     # awarded; the ack is slow
    assert f.replies == []
    f.w = REPLY_WITHIN + 0.1
    f.adds.poll()
    assert len(f.replies) == 1 and "no helper has confirmed yet" in f.replies[0][1]
    f.adds.feed(HelpAck(req.req_id, 1, GCS, 2, 2, True, 11.5))
    assert len(f.replies) == 1 and f.paths() == ["offered", "offer"]     # told once; the event has the outcome


def test_helper_lost_and_replanned_by_the_fleet_is_not_replanned_twice():
    f = Fleet(finish=70.0, late=True)
    req = f.award_to_uav1()
    f.adds.feed(HelpAck(req.req_id, 1, GCS, 2, 2, True, 11.2))
    f.targets.epochs[2] = 3                                       # groundstation.fleet.lost re-placed UAV 1's targets
    f.t = 30.0
    f.adds.poll()                                      # then its silence is noticed here too
    assert f.replans == [] and f.adds.open == {}


def test_fallback_leaves_a_target_the_helpers_mission_already_holds():
    f = Fleet(finish=70.0, late=True)
    f.award_to_uav1()                                    # awarded; every ack and claim is lost...
    f.vehicles[1].tracker.remaining = lambda: [SimpleNamespace(target=2)]   # ...but its mission holds it
    for k in range(1, 80):
        f.t = 11.0 + 0.1 * k
        f.adds.poll()
    assert f.replans == [] and f.adds.open == {} and f.paths() == ["offered", "offer"]
    assert f.replies[0][0] and "found in its mission" in f.replies[0][1]
