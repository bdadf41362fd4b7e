"""CommandServer: dispatch, ACK addressing, retries that do not re-execute, IN_PROGRESS, cancel."""
from swarmlink.mavlink.codec import over_the_wire
from swarmlink.mavlink.command_server import MAV_RESULT_CANCELLED, CommandReply, CommandServer
from swarmlink.mavlink.items import mavlink as M

GCS = (255, 190)
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = M.MAV_CMD_NAV_TAKEOFF


def long(cmd, conf=0, p1=0.0, target=(1, 1), src=GCS):
    return over_the_wire(M.MAVLink_command_long_message(*target, cmd, conf, p1, 0, 0, 0, 0, 0, 0), *src)


def cint(cmd, x=0, y=0, src=GCS):
    return over_the_wire(M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, cmd, 0, 0, 0, 0, 0, 0, x, y,
                                                       10.0), *src)


def test_dispatch_and_ack_to_sender():
    srv = CommandServer(1)
    seen = []
    srv.register(ARM, lambda req, now: seen.append(req) or M.MAV_RESULT_ACCEPTED)
    out = srv.handle(long(ARM, p1=1.0), 0)
    assert [m.get_type() for m in out] == ["COMMAND_ACK"]
    ack = out[0]
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (ARM, 0, 255, 190)
    assert seen[0].params[0] == 1.0 and seen[0].source == GCS and not seen[0].is_int


def test_unsupported_and_long_int_only_and_not_for_us():
    srv = CommandServer(1)
    srv.register(TAKEOFF, lambda r, n: 0, int_=False)
    srv.register(M.MAV_CMD_DO_REPOSITION, lambda r, n: 0, long=False)
    assert srv.handle(long(ARM), 0)[0].result == M.MAV_RESULT_UNSUPPORTED
    assert srv.handle(cint(TAKEOFF), 0)[0].result == M.MAV_RESULT_COMMAND_LONG_ONLY
    assert srv.handle(long(M.MAV_CMD_DO_REPOSITION), 0)[0].result == M.MAV_RESULT_COMMAND_INT_ONLY
    assert srv.handle(long(TAKEOFF, target=(2, 1)), 0) == []
    assert srv.handle(long(TAKEOFF, target=(0, 0)), 0)[0].result == M.MAV_RESULT_ACCEPTED


def test_command_int_carries_int_coordinates():
    srv = CommandServer(1)
    got = []
    srv.register(M.MAV_CMD_DO_REPOSITION, lambda r, n: got.append(r) or 0)
    srv.handle(cint(M.MAV_CMD_DO_REPOSITION, x=473977420, y=85455940), 0)
    assert got[0].is_int and got[0].params[4] == 473977420 and got[0].frame == M.MAV_FRAME_GLOBAL_INT


def test_retry_after_lost_ack_is_not_executed_twice():
    srv = CommandServer(1)
    srv.register(ARM, lambda r, n: M.MAV_RESULT_ACCEPTED)
    srv.handle(long(ARM), 0)
    out = srv.handle(long(ARM, conf=1), 0.5)
    assert out[0].result == M.MAV_RESULT_ACCEPTED and srv.executed == 1
    srv.handle(long(ARM, conf=0), 1.0)       # a new command: executes
    assert srv.executed == 2
    srv.handle(long(ARM, conf=1), 10.0)      # retry long after: treated as new
    assert srv.executed == 3


def test_handler_exception_gives_failed():
    srv = CommandServer(1)
    srv.register(ARM, lambda r, n: 1 / 0)
    assert srv.handle(long(ARM), 0)[0].result == M.MAV_RESULT_FAILED


def test_in_progress_progress_finish():
    srv = CommandServer(1)
    srv.register(TAKEOFF, lambda r, n: CommandReply(M.MAV_RESULT_IN_PROGRESS, 0))
    assert srv.handle(long(TAKEOFF), 0)[0].result == M.MAV_RESULT_IN_PROGRESS
    assert srv.progress(TAKEOFF, GCS, 40)[0].progress == 40
    out = srv.handle(long(TAKEOFF, conf=1), 1)        # a retry while running: progress, no re-execution
    assert out[0].result == M.MAV_RESULT_IN_PROGRESS and out[0].progress == 40 and srv.executed == 1
    assert len(srv.in_progress()) == 1
    out = srv.finish(TAKEOFF, GCS, M.MAV_RESULT_ACCEPTED, now=2)
    assert out[0].result == M.MAV_RESULT_ACCEPTED and out[0].progress == 100 and srv.in_progress() == []
    assert srv.finish(TAKEOFF, GCS, M.MAV_RESULT_ACCEPTED) == []
    assert srv.handle(long(TAKEOFF, conf=2), 3)[0].result == M.MAV_RESULT_ACCEPTED and srv.executed == 1


def test_cancel_in_progress():
    srv = CommandServer(1)
    cancelled = []
    srv.register(TAKEOFF, lambda r, n: M.MAV_RESULT_IN_PROGRESS, on_cancel=cancelled.append)
    srv.handle(long(TAKEOFF), 0)
    out = srv.cancel(TAKEOFF, GCS)
    assert out[0].result == MAV_RESULT_CANCELLED and len(cancelled) == 1
    assert srv.cancel(TAKEOFF, GCS) == []


def test_extra_messages_follow_ack():
    srv = CommandServer(1)
    srv.register(ARM, lambda r, n: CommandReply(0, messages=(M.MAVLink_mission_current_message(1, 2, 0, 0),)))
    assert [m.get_type() for m in srv.handle(long(ARM), 0)] == ["COMMAND_ACK", "MISSION_CURRENT"]
