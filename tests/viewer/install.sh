#!/bin/sh
# Mesa's software Vulkan (lavapipe), for tests/recordings.rs's headless pictures of the viewer:
# installed if missing (as root), by .ci/run and by the test itself.
set -eu
ICD=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json
if [ -f "$ICD" ]; then
    exit 0
fi
if [ "$(id -u)" != 0 ]; then
    echo "lavapipe is not installed and this is not root: install mesa-vulkan-drivers libvulkan1" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get install -y -q mesa-vulkan-drivers libvulkan1 >/dev/null 2>&1 \
    || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q mesa-vulkan-drivers libvulkan1 >/dev/null; }
test -f "$ICD"
