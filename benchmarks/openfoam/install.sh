#!/usr/bin/env bash
# Install OpenFOAM v1912 (Debian package "openfoam", which pulls openmpi-bin) for the
# icoFoam reference runs.  Idempotent: does nothing when icoFoam is already there.
# The ufvm test suite does NOT need this; tests/test_openfoam_harness.py skips without it.
set -euo pipefail

FOAM_DIR=/usr/share/openfoam   # Debian layout: etc/ here, applications in /usr/bin

have_foam() {
    command -v icoFoam >/dev/null 2>&1 && command -v gmshToFoam >/dev/null 2>&1 \
        && [ -f "$FOAM_DIR/etc/controlDict" ]
}

if have_foam; then
    echo "OpenFOAM already installed: $(dpkg-query -W -f='${Package} ${Version}' openfoam 2>/dev/null || echo icoFoam in PATH)"
else
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update
    $SUDO apt-get install -y --no-install-recommends openfoam openmpi-bin
    have_foam || { echo "openfoam installed but icoFoam not found" >&2; exit 1; }
fi

# smoke test: the applications only need WM_PROJECT_DIR to find etc/controlDict
WM_PROJECT_DIR=$FOAM_DIR icoFoam -help >/dev/null
echo "icoFoam OK (WM_PROJECT_DIR=$FOAM_DIR)"
