#!/usr/bin/env bash
# Installs the Debian packages swgraph builds against, if any is missing.
# openimageio-tools: OpenImageIO's CMake targets name its tools (iconvert ...), and find_package fails without
# them; apt-get leaves them out as a recommendation only. chromium and chromium-driver: the viewer's (swgraph ui)
# browser test.
set -euo pipefail
packages=(build-essential cmake ninja-build pkg-config python3-venv
          libopencv-dev libopencv-contrib-dev libceres-dev libeigen3-dev libopenimageio-dev openimageio-tools libopencolorio-dev
          pybind11-dev libgtest-dev libxxhash-dev libyaml-cpp-dev ffmpeg
          chromium chromium-driver)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "swgraph: installing Debian packages: ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  echo "swgraph: run as root, or: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
