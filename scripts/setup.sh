#!/usr/bin/env bash
# Set-up on a Debian machine with Python >= 3.11 (root or sudo, no display, no GPU).
# Safe to run again: it only installs what is missing.
#   - Debian's libosmesa6 (off-screen Mesa) and libimage-exiftool-perl (exiftool: the tests read
#     the images' EXIF/XMP with it)
#   - a virtual environment .venv with this project (editable) and its test extras, at the
#     versions of scripts/constraints.txt (the ones the tests and gates were measured with)
#   - PyOpenGL 3.1.10 over pyrender's pin (3.1.0 cannot create an OSMesa context)
# and ends by rendering one frame off-screen.
set -euo pipefail
cd "$(dirname "$0")/.."

debs=()
ldconfig -p 2>/dev/null | grep -q 'libOSMesa\.so' || debs+=(libosmesa6)
command -v exiftool >/dev/null || debs+=(libimage-exiftool-perl)  # the tests read the images' EXIF/XMP with it
if [ "${#debs[@]}" -gt 0 ]; then
  echo "setup: installing Debian's ${debs[*]}" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq "${debs[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$PY" -m venv .venv
fi
VPY=.venv/bin/python
stamp=".venv/.uavbench-$(cat pyproject.toml scripts/constraints.txt | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "setup: installing Python packages into .venv (versions: scripts/constraints.txt)" >&2
  "$VPY" -m pip install -q --disable-pip-version-check -c scripts/constraints.txt -e ".[dev]"
  touch "$stamp"
fi
if [ "$("$VPY" -c 'import OpenGL; print(OpenGL.__version__)')" != "3.1.10" ]; then
  "$VPY" -m pip install -q --disable-pip-version-check --no-deps "PyOpenGL==3.1.10"
fi
PYOPENGL_PLATFORM=osmesa "$VPY" -m scenegen.render >&2
