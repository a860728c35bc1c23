"""The explorer node logs each decision once (it logged every plan twice: as the "plan" record and
as the transition that follows it with the same reason, a few ms apart)."""
import pytest
from explore_doubles import KinematicNavClient
from test_exploration_explorer import ListStrategy, run

from segue.exploration.explorer import Explorer, ExplorerConfig

pytest.importorskip("rospy")
from segue.ros.explorer_node import status_log_line  # noqa: E402


def test_every_decision_is_logged_once():
    nav = KinematicNavClient((0.5, 0.5, 0.0), speed_mps=1.0)
    ex = Explorer(ListStrategy([(2.5, 0.5, 0.0), (2.5, 2.5, 1.0)]), nav,
                  ExplorerConfig(status_period_s=1.0))
    ex.start()
    run(ex, nav)
    lines = [ln for ln in (status_log_line(s) for s in ex.history) if ln is not None]
    reasons = [ln.split("] ", 1)[1] for ln in lines]
    planned = [r for r in reasons if r.startswith("planned goal")]
    assert len(planned) == 2  # both goals, each once
    assert len(set(planned)) == 2
    for a, b in zip(reasons, reasons[1:]):
        assert a != b, f"logged twice in a row: {a}"
    assert lines[-1] == "explorer: [done] list exhausted"
    # the plan records are still in the history (and on ~status), only not logged
    assert sum(s.event == "plan" for s in ex.history) == 3
    assert all(status_log_line(s) is None for s in ex.history if s.event != "transition")
