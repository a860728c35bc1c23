#!/usr/bin/env bash
# Python 3.8 checks: a ROS Noetic robot runs Ubuntu 20.04, whose Python is 3.8.
#
#   check_py38.sh lint              vermin: no syntax or standard-library API newer than 3.8
#   check_py38.sh test WS [XML]     the ROS-free pytest suite under Python 3.8, in a venv with
#                                   Ubuntu 20.04's library versions from PyPI (numpy 1.17, scipy
#                                   1.3, PyYAML 5.3, matplotlib 3.1, OpenCV 4.2, Pillow 7.0), with
#                                   segue._core compiled for that Python against pybind11 2.4
#                                   and the workspace WS's libsegue_core
#
# The venv is cached in .build/py38 (rebuilt when the pins below change; the first run downloads
# about 120 MB from PyPI and takes 1-2 minutes). The Python 3.8 interpreter: $SEGUE_PY38, else
# pyenv's (`pyenv root`/versions/3.8.*), else python3.8 on PATH. Without one the test is skipped
# with a message, or fails when SEGUE_REQUIRE_PY38=1.
#
# Left out of the 3.8 run: test files that import rospy / segue.ros (Noetic's rospy is not on
# PyPI; the ROS wiring is tested by rostest under Debian's Python) or torch (the dinov2 tests).
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
mode=${1:-}
venv=$repo/.build/py38
vermin_bin=${SEGUE_TOOLS_DIR:-$repo/.build/tools}/bin/vermin

# Ubuntu 20.04 (focal) versions, or the nearest release on PyPI with a cp38 wheel.
pins=(
  numpy==1.17.4 scipy==1.3.3 PyYAML==5.3.1 matplotlib==3.1.2 opencv-python-headless==4.2.0.34
  Pillow==7.0.0 pybind11==2.4.3 pycollada==0.7.1 tqdm==4.30.0 threadpoolctl==2.1.0
  psutil==5.5.1 lxml==4.5.0
  # the test tools only (not run-time dependencies)
  "pytest==8.3.5" "hypothesis==6.113.0"
)

case "$mode" in
lint)
  if [ ! -x "$vermin_bin" ]; then
    echo "check_py38: vermin is not installed in .build/tools (run scripts/setup_deps.sh)" >&2
    exit 1
  fi
  cd "$repo"
  # --eval-annotations is off: every module has `from __future__ import annotations`, and the
  # dataclass fields that segue.config.from_dict evaluates are read on 3.8 by field_hints
  # (test/python/test_config_py38.py).
  out=$("$vermin_bin" -t=3.8- --violations --no-tips --no-make-paths-absolute \
        segue scripts test bench 2>&1) || { echo "$out"; echo "vermin: code needs Python > 3.8"; exit 1; }
  echo "vermin: all code runs on Python 3.8"
  ;;
test)
  ws=${2:?usage: check_py38.sh test WS [JUNIT_XML]}
  xml=${3:-}
  py=${SEGUE_PY38:-}
  if [ -z "$py" ]; then
    root=$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")
    py=$(ls -d "$root"/versions/3.8.*/bin/python3.8 2>/dev/null | sort -V | tail -n 1 || true)
  fi
  if [ -z "$py" ]; then py=$(command -v python3.8 || true); fi
  if [ -z "$py" ] || ! "$py" -c 'import sys; assert sys.version_info[:2] == (3, 8)' 2>/dev/null; then
    echo "check_py38: SKIPPED: no Python 3.8 interpreter found (set SEGUE_PY38=/path/to/python3.8)"
    [ "${SEGUE_REQUIRE_PY38:-0}" = 1 ] && { echo "check_py38: SEGUE_REQUIRE_PY38=1: a failure"; exit 1; }
    exit 0
  fi
  stamp="$py ${pins[*]}"
  if [ ! -x "$venv/bin/python" ] || [ "$(cat "$venv/.pins" 2>/dev/null)" != "$stamp" ]; then
    echo "check_py38: creating $venv with $("$py" --version) and ${pins[*]}"
    rm -rf "$venv"
    "$py" -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check --prefer-binary "${pins[@]}" 2>&1 \
      | grep -v "is ignored: it is neither" || true
    "$venv/bin/python" -c 'import numpy, scipy, yaml, matplotlib, cv2, pybind11' \
      || { echo "check_py38: the venv is incomplete"; rm -rf "$venv"; exit 1; }
    echo "$stamp" > "$venv/.pins"
  fi
  "$venv/bin/python" -c 'import numpy, scipy, yaml, matplotlib, cv2, pybind11, sys
print("check_py38: Python %s, numpy %s, scipy %s, PyYAML %s, matplotlib %s, OpenCV %s, pybind11 %s"
      % (sys.version.split()[0], numpy.__version__, scipy.__version__, yaml.__version__,
         matplotlib.__version__, cv2.__version__, pybind11.__version__))'

  # segue._core for Python 3.8 against pybind11 2.4's headers, linked to the workspace's core.
  lib=$ws/devel/lib
  [ -f "$lib/libsegue_core.so" ] || { echo "check_py38: $lib/libsegue_core.so missing (make build)"; exit 1; }
  overlay=$venv/overlay
  ext=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
  so=$overlay/segue/_core$ext
  newest=$(ls -t "$repo"/src/python/* "$repo"/include/segue/core/* "$lib"/libsegue_*.so | head -n 1)
  if [ ! -f "$so" ] || [ "$newest" -nt "$so" ]; then
    mkdir -p "$overlay/segue"
    py_inc=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
    pb_inc=$("$venv/bin/python" -c 'import pybind11; print(pybind11.get_include())')
    # the simulator library (rasteriser, A*; Embree's ray caster when it was built with it)
    sim_libs=() sim_flags=()
    if [ -f "$lib/libsegue_sim.so" ]; then
      sim_libs=(-lsegue_sim)
      # (the output first: grep -q closing the pipe early fails the pipeline under pipefail)
      linked=$(ldd "$lib/libsegue_sim.so" || true)
      case "$linked" in *libembree*) sim_flags=(-DSEGUE_WITH_EMBREE=1) ;; esac
    fi
    cxx=(c++)
    command -v ccache >/dev/null && cxx=(ccache c++)
    echo "check_py38: compiling segue._core for Python 3.8 (pybind11 $("$venv/bin/python" -c \
      'import pybind11; print(pybind11.__version__)'), -std=c++17)"
    # shellcheck disable=SC2046
    "${cxx[@]}" -std=c++17 -O1 -shared -fPIC -fvisibility=hidden -Wall -Wextra -Werror \
      -isystem "$pb_inc" -isystem "$py_inc" -I "$repo/include" \
      $(pkg-config --cflags-only-I eigen3 opencv4 | sed 's/-I/-isystem /g') \
      "${sim_flags[@]}" "$repo"/src/python/*.cpp -L "$lib" -lsegue_core "${sim_libs[@]}" \
      -Wl,-rpath,"$lib" -o "$so.tmp"
    mv "$so.tmp" "$so"
  fi

  cd "$repo"
  ignore=()
  for f in test/python/test_*.py; do
    if grep -qE '^\s*(import|from) (rospy|torch|segue\.ros)\b|^from segue\.perception\.dinov2' "$f"; then
      ignore+=("--ignore=$f")
    fi
  done
  echo "check_py38: left out (rospy / torch): ${ignore[*]#--ignore=}"
  junit=()
  [ -n "$xml" ] && junit=("--junitxml=$xml" -o junit_suite_name=pytest_py38)
  rc=0
  env -u PYTHONPATH -u PYTHONHOME PYTHONPATH="$repo:$overlay" PYTHONDONTWRITEBYTECODE=1 \
    "$venv/bin/python" -m pytest -p no:cacheprovider -q -ra "${ignore[@]}" "${junit[@]}" \
    test/python || rc=$?
  if [ $rc -eq 5 ]; then echo "check_py38: pytest collected no tests: a failure"; exit 1; fi
  exit $rc
  ;;
*)
  echo "usage: check_py38.sh lint | test WS [JUNIT_XML]" >&2
  exit 2
  ;;
esac
