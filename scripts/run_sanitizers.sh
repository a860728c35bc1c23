#!/usr/bin/env bash
# The C++ under AddressSanitizer + UndefinedBehaviorSanitizer, in a second build folder:
#   - the core's gtests (segue_core_gtest) and the ROS shells' gtests (segue_ros_gtest, which fuzz
#     PointCloud2 layouts through the checks and pcl::fromROSMsg), leak checking on;
#   - the ROS shells themselves: the standalone occupancy_mapper_node and pose_scorer_node under
#     the faults rostest (malformed clouds, a clock that jumps back) and occupancy_mapper_node
#     under the ground-frame rostest. A nodelet manager is not sanitized, so it cannot load
#     sanitized plugins: the standalone nodes carry the same classes.
# Any sanitizer report aborts the process and fails this script.
#   usage: scripts/run_sanitizers.sh [WORKSPACE] [RESULTS_DIR]
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
ws=${1:-$repo/.build/asan_ws}
results=${2:-$ws/test_results}
mkdir -p "$ws/src" "$results"
ln -sfn "$repo" "$ws/src/segue"
# Debian's python3 (never a pyenv one first on PATH), and nothing from the main build's environment
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
unset CMAKE_PREFIX_PATH ROS_PACKAGE_PATH PYTHONPATH LD_LIBRARY_PATH PKG_CONFIG_PATH ROSLISP_PACKAGE_DIRECTORIES

targets=(segue_core_gtest segue_ros_gtest occupancy_mapper_node pose_scorer_node segue_generate_messages)
echo "sanitizers: building ${targets[*]} with -fsanitize=address,undefined in $ws"
if ! (cd "$ws" && catkin_make -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCMAKE_BUILD_TYPE=Release \
        -DCATKIN_ENABLE_TESTING=ON -DSEGUE_SANITIZE=ON -j"${JOBS:-2}" "${targets[@]}") > "$ws/build.log" 2>&1; then
  tail -n 60 "$ws/build.log"
  echo "sanitizers: BUILD FAILED (full log: $ws/build.log)"
  exit 1
fi
# shellcheck disable=SC1091
set +u  # catkin's setup scripts read unset variables
source "$ws/devel/setup.bash"
set -u
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
failures=()
for t in segue_core_gtest segue_ros_gtest; do
  bin=$(find "$ws/devel" -type f -name "$t" -perm -u+x | head -n 1)
  if [ -z "$bin" ]; then failures+=("$t (not built)"); continue; fi
  echo "sanitizers: $t"
  if ! ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 "$bin" --gtest_brief=1 \
        --gtest_output="xml:$results/asan-$t.xml" > "$ws/$t.log" 2>&1; then
    tail -n 60 "$ws/$t.log"
    failures+=("$t")
  else
    grep -E '^\[  PASSED  \]' "$ws/$t.log" || true
  fi
done

# The ROS shells under rostest, with the sanitized standalone nodes: the faults rostest and the
# ground-frame one (SEGUE_SANITIZE_ROSTEST=0 skips them). The heap-buffer-overflow READ in
# ~pcl::PointCloud once reported here was our sanitized TU's Eigen freeing libpcl's buffers the
# handmade-aligned way (EIGEN_MALLOC_ALREADY_ALIGNED is off under __SANITIZE_ADDRESS__), fixed in
# CMakeLists.txt; test/cpp_ros/test_pcl_allocator.cpp keeps it fixed.
if [ "${SEGUE_SANITIZE_ROSTEST:-1}" != 0 ]; then
  # ROS' own libraries keep singletons to exit: no leak checking for the nodes.
  export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
  export ROS_TEST_RESULTS_DIR=$ws/rostest_results
  for spec in "occupancy_mapper_faults.test nodelets:=false" "occupancy_mapper_ground.test"; do
    name=${spec%%.test*}
    log=$ws/rostest_$name.log
    echo "sanitizers: $spec with the sanitized standalone nodes"
    # shellcheck disable=SC2086  # the spec is the file and its arguments
    if ! rostest --text segue $spec > "$log" 2>&1; then
      tail -n 80 "$log"
      failures+=("$name.test under ASan/UBSan")
    fi
    if grep -qE 'ERROR: AddressSanitizer|runtime error:' "$log" "${ROS_HOME:-$HOME/.ros}"/log/latest/*.log 2>/dev/null; then
      grep -hE -A12 'ERROR: AddressSanitizer|runtime error:' "$log" | head -n 40
      failures+=("sanitizer report in the nodes of $name.test")
    fi
    grep -E '^Ran [0-9]+ test|^OK|^FAILED' "$log" | head -n 2 || true
  done
  find "$ROS_TEST_RESULTS_DIR" -name '*.xml' -exec cp {} "$results/" \; 2>/dev/null
else
  echo "sanitizers: the rostests with the sanitized nodes skipped (SEGUE_SANITIZE_ROSTEST=0)"
fi

if ((${#failures[@]})); then
  echo "sanitizers: FAILED: ${failures[*]}"
  exit 1
fi
echo "sanitizers: clean (the core and ROS-shell gtests, and the rostests of the standalone nodes, under ASan/UBSan)"
