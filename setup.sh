#!/usr/bin/env bash
# jellywarp set-up: Debian packages, a virtual environment in .venv, scikit-umfpack built against
# the system SuiteSparse, and jellywarp itself (editable). Idempotent: a second run only checks.
#
#   ./setup.sh            everything a user needs (pyvista, and ffmpeg for MP4 animations)
#   ./setup.sh --tests    what the test suite needs (pyvista included; no ffmpeg: GIFs instead)
#
# Works as root on a fresh Debian 12 with Python 3.11; as another user it uses sudo for apt.
set -euo pipefail
cd "$(dirname "$0")"

extras="full"
[ "${1:-}" = "--tests" ] && extras="test"

say() { printf '[setup] %s\n' "$*" >&2; }

# 1. Debian packages: the UMFPACK headers and library, SWIG for the wrapper, an optimized BLAS
#    (UMFPACK factors about twice as fast with OpenBLAS as with the reference BLAS), and venv.
pkgs=(swig libsuitesparse-dev libopenblas0 pkg-config gcc python3-dev python3-venv)
if [ "$extras" = "full" ]; then pkgs+=(ffmpeg); fi   # `jellywarp render`: MP4 with it, GIF without
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  say "installing Debian packages: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. The virtual environment.
py=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $($py --version)"
  $py -m venv .venv
fi
pip=(.venv/bin/python -m pip --disable-pip-version-check -q)

# 3. scikit-umfpack 0.4.2 ships as source only, and meson 1.10 and newer break its SWIG step
#    against Debian 12's SuiteSparse 5 ("umfpack_dep not found"): build it with meson < 1.10.
#    pip reads PIP_CONSTRAINT or PIP_BUILD_CONSTRAINT for the build environment, by version.
if ! .venv/bin/python -c "import scikits.umfpack" 2>/dev/null; then
  say "building scikit-umfpack 0.4.2 (a minute or two)"
  constraints=$(mktemp)
  echo 'meson<1.10' > "$constraints"
  "${pip[@]}" install 'numpy>=2' 'scipy>=1.11'
  PIP_CONSTRAINT="$constraints" PIP_BUILD_CONSTRAINT="$constraints" \
    "${pip[@]}" install 'scikit-umfpack==0.4.2'
  rm -f "$constraints"
fi

# 4. jellywarp and its Python dependencies.
say "installing jellywarp[$extras]"
"${pip[@]}" install -e ".[$extras]"

# 5. A real solve, so a module that wraps nothing useful is caught here and not mid-run.
.venv/bin/python - <<'EOF'
import numpy as np, scipy.sparse as sp
import scikits.umfpack as um
n = 200
a = sp.diags([-1.0, 2.1, -1.3], [-1, 0, 1], shape=(n, n), format="csc")
x = np.linspace(0.0, 1.0, n)
lu = um.splu(a)
res = np.linalg.norm(a @ lu.solve(a @ x) - a @ x) / np.linalg.norm(a @ x)
assert res < 1e-12, f"scikit-umfpack solve is wrong (residual {res:.2e})"
print(f"[setup] scikit-umfpack works: test solve residual {res:.1e}")
EOF
