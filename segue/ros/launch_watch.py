"""Exit status of a roslaunch run: which required node died, and how.

roslaunch ends every node when a ``required="true"`` node exits, and then exits 0 itself, whether
the node finished its work (the explorer with ``shutdown_when_done``) or crashed (the sim, a
SIGKILL). This reads roslaunch's output and tells the two apart::

    python3 -m segue.ros.launch_watch roslaunch segue sim_explore.launch   # run and watch
    python3 -m segue.ros.launch_watch --log demo.log                       # check a log

It exits 0 when no node died or every required node that ended finished cleanly (exit code 0),
else 1 after a line naming each node that died and its exit code; a roslaunch that failed itself
keeps its own non-zero status.
"""
from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass

_REQUIRED = re.compile(r"REQUIRED process \[([^\]]+)\] has died!")
_DIED = re.compile(r"process has died(?: \[(?:pid \d+, )?exit code (-?\d+))?")
_CLEAN = "process has finished cleanly"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


@dataclass(frozen=True)
class Death:
    """A required node that ended: its roslaunch name, whether it finished cleanly (exit code
    0), and its exit code (None: roslaunch did not say)."""

    name: str
    clean: bool
    exit_code: int | None = None

    def describe(self) -> str:
        if self.clean:
            return f"required node {self.name} finished cleanly"
        if self.exit_code is None:
            how = "no exit code"
        elif self.exit_code < 0:
            how = f"killed by signal {-self.exit_code}"
        else:
            how = f"exit code {self.exit_code}"
        return f"required node {self.name} died ({how})"


class Watcher:
    """Feed roslaunch's output line by line; :attr:`deaths` lists the required nodes that
    ended."""

    def __init__(self) -> None:
        self.deaths: list[Death] = []
        self._pending: str | None = None

    def feed(self, line: str) -> None:
        line = _ANSI.sub("", line)
        m = _REQUIRED.search(line)
        if m:
            self._pending = m.group(1)
            return
        if self._pending is None:
            return
        d = _DIED.search(line)
        if d:
            code = d.group(1)
            self.deaths.append(Death(self._pending, False, None if code is None else int(code)))
            self._pending = None
        elif _CLEAN in line:
            self.deaths.append(Death(self._pending, True, 0))
            self._pending = None

    def feed_all(self, lines: Iterable[str]) -> Watcher:
        for line in lines:
            self.feed(line)
        return self

    @property
    def failures(self) -> list[Death]:
        return [d for d in self.deaths if not d.clean]

    def verdict(self) -> tuple[int, str]:
        """(exit status, message)."""
        bad = self.failures
        if bad:
            return 1, "; ".join(d.describe() for d in bad) + ": the run did not finish"
        if self.deaths:
            return 0, "; ".join(d.describe() for d in self.deaths)
        return 0, "no required node died"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 2
    if argv[0] == "--log":
        if len(argv) != 2:
            print("usage: launch_watch --log FILE", file=sys.stderr)
            return 2
        with open(argv[1], errors="replace") as f:
            status, msg = Watcher().feed_all(f).verdict()
        print(f"launch_watch: {msg}", file=sys.stderr)
        return status
    w = Watcher()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            errors="replace")
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            w.feed(line)
        rc = proc.wait()
    except KeyboardInterrupt:  # roslaunch got the SIGINT too; let it finish its shutdown
        rc = proc.wait()
    status, msg = w.verdict()
    print(f"launch_watch: {msg}", file=sys.stderr, flush=True)
    return rc if rc != 0 else status


if __name__ == "__main__":
    raise SystemExit(main())
