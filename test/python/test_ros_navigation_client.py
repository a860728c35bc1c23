"""ActionlibNavigationClient notices a lost move_base within seconds (status silent or its
connections gone), and cancels another instance's goal by id; with fakes (ros_fakes, no master)."""
from types import SimpleNamespace

import pytest
from actionlib_msgs.msg import GoalStatusArray
from ros_fakes import install

from segue.navigation import Pose2D
from segue.ros import navigation as nav


@pytest.fixture
def ros(monkeypatch):
    return install(monkeypatch)


def test_lost_server_is_noticed_from_silence_and_disconnection(ros, monkeypatch):
    now = [1000.0]
    monkeypatch.setattr(nav, "time", SimpleNamespace(monotonic=lambda: now[0]))
    client = nav.ActionlibNavigationClient("move_base", "map", status_timeout_s=2.0)
    ac = client._client
    connected = [True]
    server = "/move_base"
    for pub in (ac.pub_goal, ac.pub_cancel):
        pub.impl = SimpleNamespace(has_connection=lambda caller: connected[0] and caller == server)
    for sub in (ac.result_sub, ac.feedback_sub):
        sub.impl = SimpleNamespace(connections=[SimpleNamespace(callerid_pub=server)])
    assert not client.server_ready()  # no status yet

    def status():
        msg = GoalStatusArray()
        msg._connection_header = {"callerid": server}
        ac.last_status_msg = msg
        client._on_status(msg)

    status()
    assert client.server_ready()
    now[0] += 1.5
    assert client.server_ready() and client.status_age_s() == pytest.approx(1.5)
    now[0] += 1.0  # 2.5 s without status: lost
    assert not client.server_ready()
    status()
    assert client.server_ready()
    connected[0] = False  # the process died: its connections drop at once
    assert not client.server_ready()

    ros.set_time(5.0)
    client.send(Pose2D(1.0, 2.0, 0.5))
    goal_id = client.goal_id
    assert goal_id and ac.pub_goal.msgs[-1].goal_id.id == goal_id
    client.cancel_goal_id(goal_id)
    assert ac.pub_cancel.msgs[-1].id == goal_id
