"""segue.ros.launch_watch: a run whose required node died exits non-zero and names the node."""
import sys

from segue.ros.launch_watch import Watcher, main

BAR = "=" * 80
SIM_DIED = f"""\
[sim-1] process has died [pid 4242, exit code -9, cmd /ws/segue/scripts/sim __name:=sim].
log file: /root/.ros/log/x/sim-1*.log
\x1b[1;31m{BAR}REQUIRED process [sim-1] has died!
process has died [pid 4242, exit code -9, cmd /ws/segue/scripts/sim __name:=sim].
log file: /root/.ros/log/x/sim-1*.log
Initiating shutdown!
{BAR}\x1b[0m
[explorer-7] killing on exit
"""

EXPLORER_DONE = f"""\
explorer: results written to /tmp/out
{BAR}REQUIRED process [explorer-7] has died!
process has finished cleanly
log file: /root/.ros/log/x/explorer-7*.log
Initiating shutdown!
"""


def test_a_sim_that_died_fails_the_run_and_is_named():
    status, msg = Watcher().feed_all(SIM_DIED.splitlines()).verdict()
    assert status == 1
    assert "sim-1 died (killed by signal 9)" in msg


def test_a_clean_end_of_the_explorer_is_success():
    w = Watcher().feed_all(EXPLORER_DONE.splitlines())
    assert w.verdict()[0] == 0 and [d.name for d in w.deaths] == ["explorer-7"]
    assert Watcher().feed_all(["nothing to see"]).verdict() == (0, "no required node died")


def test_log_mode_and_wrapper_mode(tmp_path, capsys):
    log = tmp_path / "run.log"
    log.write_text(SIM_DIED)
    assert main(["--log", str(log)]) == 1
    assert "sim-1 died" in capsys.readouterr().err
    log.write_text(EXPLORER_DONE)
    assert main(["--log", str(log)]) == 0
    # wrapping a command: its output passes through, its failure status is kept
    code = f"import sys; sys.stdout.write({SIM_DIED!r})"
    assert main([sys.executable, "-c", code]) == 1
    assert main([sys.executable, "-c", "raise SystemExit(3)"]) == 3
