#!/usr/bin/env bash
# make demo: an exploration of the embedded apartment through the whole ROS graph,
#   roslaunch segue sim_explore.launch headless:=true
# on its own ROS master (a free port), showing progress; the results go into an output folder
# (out/demo-<date>/ or $SEGUE_DEMO_OUT) named at the end. Runs inside the workspace's
# environment (the Makefile sources devel/setup.bash). Extra arguments go to roslaunch
# (e.g. method:=segue-is). The demo runs SeGuE with the package's termination gates (gates:=true),
# so that it ends on its own in the apartment: with tau alone (the paper's rule, gates:=false)
# SeGuE does not stop there before a long budget (README, Known limitations).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${SEGUE_DEMO_OUT:-$repo/out/demo-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
out=$(cd "$out" && pwd)
log=$out/demo.log
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# loopback only: the master and every node bind 127.0.0.1, nothing listens on the network
export ROS_IP=127.0.0.1
unset ROS_HOSTNAME
export ROS_MASTER_URI=http://127.0.0.1:$port
export ROS_HOME=${ROS_HOME:-$repo/.build/ros_home}
wall_limit=${SEGUE_DEMO_WALL_S:-480}

echo "== make demo: exploring the embedded apartment (sim_explore.launch, method segue-us, gates:=true)"
echo "   ROS master on port $port; full log: $log; results: $out"
start=$(date +%s)
set +e
# progress on screen: the explorer's decisions, the simulator's clock, the semantic map's coverage
timeout --signal=INT --kill-after=30 "$wall_limit" \
  roslaunch -p "$port" segue sim_explore.launch headless:=true gates:=true output_dir:="$out" "$@" 2>&1 \
  | tee "$log" \
  | grep --line-buffered -E \
      "explorer: \[|explorer: results|sim: t=|semantic_mapper: [0-9]+ sets|ERROR|FATAL|Traceback" \
  | sed -u -E 's/\x1b\[[0-9;]*m//g; s/\[(INFO|WARN|ERROR)\] \[[0-9.]+, ([0-9]+)(\.[0-9])?[0-9]*\]: /[t=\2\3 s] /'
rc=${PIPESTATUS[0]}
set -e
elapsed=$(( $(date +%s) - start ))

missing=()
for f in semantic_map.npz semantic_map.json semantic_map_occupancy.pgm semantic_map_occupancy.yaml \
         semantic_map_classes.png map_metrics.json trajectory.png trajectory.csv exploration.json; do
  [ -s "$out/$f" ] || missing+=("$f")
done
echo
if [ $rc -eq 124 ]; then echo "== the demo ran into its wall-clock limit of ${wall_limit} s"; fi
# roslaunch exits 0 when a required node dies: name the node that did (the sim, a crash)
if ! died=$(/usr/bin/python3 -m segue.ros.launch_watch --log "$log" 2>&1); then
  echo "== make demo FAILED: ${died#launch_watch: }"
  echo "   last lines of $log:"
  tail -n 30 "$log"
  exit 1
fi
if ((${#missing[@]})); then
  echo "== make demo FAILED after ${elapsed} s (roslaunch exit $rc); missing: ${missing[*]}"
  echo "   last lines of $log:"
  tail -n 30 "$log"
  exit 1
fi
/usr/bin/python3 - "$out" <<'PY'
import json, sys
from pathlib import Path
d = Path(sys.argv[1])
e = json.loads((d / "exploration.json").read_text())
m = json.loads((d / "map_metrics.json").read_text())
dur = e.get("duration_s") or 0.0
print(f"== exploration {e['state']}: {e['reason']}")
print(f"   {e['goals_sent']} goals sent, {e['goals_reached']} reached, {e['goals_failed']} failed; "
      f"{e['path_length_m']:.1f} m driven in {dur:.0f} s of simulated time")
ent = m.get("average_entropy_nats")
print(f"   coverage {m['coverage']:.3f}, average entropy "
      f"{'n/a' if ent is None else format(ent, '.3f')} nats; {m['frames_fused']} camera frames fused")
PY
echo "== make demo done in ${elapsed} s; results in $out:"
ls -1 "$out" | sed 's/^/   /'
