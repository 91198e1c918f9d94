#!/usr/bin/env bash
# Run here, once per session, before the GPU benchmark on a lent device
# (docs/performance.md, "On a GPU"): fetches what the device machine lacks and
# cannot download (it reaches no network) into three folders that git ignores
# through .git/info/exclude and that the device tool carries:
#   .whl/      wheels of the package's dependencies for the device's Python 3.12
#   .gl/       Debian's GL loader libraries (EGL, GLVND), unpacked there
#   .devdata/  the examples' meshes and probe, beside the copy of the repository
#              there as ../shared/data (the examples read them from there)
# Then: the device tool's run with carry [".whl", ".gl", ".devdata"] and the
# command `bash scripts/device_bench.sh`.
set -euo pipefail
cd "$(dirname "$0")/.."
for folder in .whl .gl .devdata; do
    grep -qx "/$folder/" .git/info/exclude 2>/dev/null || echo "/$folder/" >> .git/info/exclude
done
mkdir -p .whl .gl .devdata/data/models .devdata/data/probes .devdata/data/desk
# numpy, OpenCV and Pillow are in the device's image; the rest travels.
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    -d .whl moderngl glcontext trimesh OpenEXR pydantic pydantic-core annotated-types typing-inspection \
    typing-extensions
mkdir -p /tmp/amd64/partial
apt_opts=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64)
apt-get "${apt_opts[@]}" update -qq
(cd .gl && apt-get "${apt_opts[@]}" download libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
shared=../shared/data
cp "$shared"/models/{spot,stanford-bunny,teapot}.obj .devdata/data/models/
cp "$shared"/probes/grace.hdr .devdata/data/probes/
cp "$shared"/desk/{camera_parameters.xml,marker.png,plane.obj,plane.mtl,real_static_scene.png} .devdata/data/desk/
du -sh .whl .gl .devdata
