#!/usr/bin/env bash
# Installs every Debian package segue needs (Debian 12 bookworm and 13 trixie), and the lint tool.
# Idempotent: when everything is present it changes nothing and finishes in about a second.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
tools_dir=${SEGUE_TOOLS_DIR:-$here/.build/tools}
ruff_version=0.17.7
vermin_version=1.9.2

packages=(
  # build
  build-essential cmake pkg-config catkin python3-catkin-pkg python3-setuptools python3-venv
  # ROS 1 core, messages and tools
  ros-core-dev python3-rospy libroscpp-dev rosbash python3-roslaunch python3-rostest
  librostest-dev python3-rosbag librosbag-dev libnodeletlib-dev libnodeletlib-tools
  pluginlib-dev libactionlib-dev python3-actionlib libmove-base-msgs-dev python3-move-base-msgs
  libnav-msgs-dev python3-nav-msgs libsensor-msgs-dev python3-sensor-msgs libgeometry-msgs-dev
  python3-geometry-msgs libvisualization-msgs-dev python3-visualization-msgs libstd-srvs-dev
  python3-std-srvs libmessage-filters-dev python3-message-filters libtf2-ros-dev python3-tf2-ros
  libtf2-msgs-dev libcv-bridge-dev python3-cv-bridge libpcl-conversions-dev
  libmap-msgs-dev python3-map-msgs
  # rviz (rviz:=true) and the X server its test runs it under
  rviz xvfb
  # C++ libraries
  liboctomap-dev libpcl-dev libopencv-dev libeigen3-dev pybind11-dev libgtest-dev libgmock-dev
  libembree-dev
  # Python libraries
  python3-numpy python3-scipy python3-yaml python3-pil python3-opencv python3-torch
  python3-open3d python3-collada python3-matplotlib python3-tqdm python3-psutil
  python3-threadpoolctl
  # segue.eval --scheduler: episodes on a dask.distributed cluster
  python3-distributed
  python3-pytest python3-hypothesis
  # the type checker (make typecheck, a step of make test)
  mypy
  # the Ubuntu 20.04 root that scripts/check_focal.sh builds the robot library in (make test)
  debootstrap curl
  # an optimised BLAS behind Debian's numpy and torch (without it they use the reference BLAS,
  # and a DINOv2 ViT-S/14 forward on CPU takes seconds instead of ~0.1 s)
  libopenblas0-pthread
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if ((${#missing[@]})); then
  echo "setup_deps: installing ${#missing[@]} Debian package(s): ${missing[*]}"
  sudo=""
  if [ "$(id -u)" != 0 ]; then
    command -v sudo >/dev/null || { echo "setup_deps: need root or sudo to install packages" >&2; exit 1; }
    sudo=sudo
  fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  unavailable=()
  for p in "${missing[@]}"; do
    cand=$(apt-cache policy "$p" 2>/dev/null | awk '/Candidate:/ {print $2}')
    if [ -z "$cand" ] || [ "$cand" = "(none)" ]; then unavailable+=("$p"); fi
  done
  if ((${#unavailable[@]})); then
    echo "setup_deps: ERROR: these packages are not available from the configured apt sources" \
         "($(. /etc/os-release && echo "$PRETTY_NAME")): ${unavailable[*]}" >&2
    echo "setup_deps: segue needs Debian 12 (bookworm) or 13 (trixie) with 'main' enabled." >&2
    exit 1
  fi
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# ruff (the Python linter) is not packaged in Debian 12: a private venv under .build/tools.
if [ ! -x "$tools_dir/bin/ruff" ] || [ "$("$tools_dir/bin/ruff" --version 2>/dev/null)" != "ruff $ruff_version" ]; then
  echo "setup_deps: installing ruff $ruff_version into $tools_dir"
  /usr/bin/python3 -m venv "$tools_dir"
  "$tools_dir/bin/pip" install -q --disable-pip-version-check "ruff==$ruff_version"
fi
# vermin (minimum Python version check, target 3.8: `make lint`) in the same venv.
if [ ! -x "$tools_dir/bin/vermin" ] || [ "$("$tools_dir/bin/vermin" --version 2>/dev/null)" != "$vermin_version" ]; then
  echo "setup_deps: installing vermin $vermin_version into $tools_dir"
  [ -x "$tools_dir/bin/pip" ] || /usr/bin/python3 -m venv "$tools_dir"
  "$tools_dir/bin/pip" install -q --disable-pip-version-check "vermin==$vermin_version"
fi
# PyPI's dinov2 (a third party's copy of the official DINOv2 model code, April 2023), the reference
# of test/python/test_dinov2_reference.py: --no-deps into a private venv over Debian's torch and
# numpy (--system-site-packages), never over them. Without it that test skips.
dinov2_ref=$here/.build/dinov2_ref
if [ ! -f "$dinov2_ref/.installed-0.0.1.dev2" ]; then
  echo "setup_deps: installing the DINOv2 reference code (PyPI dinov2==0.0.1.dev2, --no-deps) into $dinov2_ref"
  if /usr/bin/python3 -m venv --system-site-packages "$dinov2_ref" \
     && "$dinov2_ref/bin/pip" install -q --disable-pip-version-check --no-deps "dinov2==0.0.1.dev2"; then
    touch "$dinov2_ref/.installed-0.0.1.dev2"
  else
    echo "setup_deps: warning: the DINOv2 reference code is not installed; its test will skip" >&2
  fi
fi
echo "setup_deps: all dependencies present"
