#!/usr/bin/env bash
# The CUDA build, checked without a GPU: `cargo build --release -p xtask --features cuda` with
# a CUDA 13.0 toolkit made of PyPI's wheels, then clippy with the feature; fails on any
# warning in our own code. Run it before landing a change to nest-model (it is not part of
# .ci/run: about 20 minutes on 2 cores, most of them nvcc compiling candle's kernels).
#
#   bash scripts/cuda-build.sh              # toolkit, build, clippy
#   bash scripts/cuda-build.sh --no-clippy  # toolkit and build only
#   bash scripts/cuda-build.sh --env        # toolkit only; prints the environment to `eval`
#
# Needs python3 (venv, pip), gcc and a reachable PyPI. Everything it makes lives under the
# target directory (CARGO_TARGET_DIR, default ./target):
#   target/cuda-toolkit/  a venv with the pinned NVIDIA wheels (nvcc, nvvm, crt, cudart,
#                         cccl, nvrtc, cuBLAS, cuRAND), the unversioned lib*.so links and a
#                         link-time stub of libcuda (lib/stubs/libcuda.so, never loaded)
#   target/cuda/          the CUDA build's own cargo target directory, so that it never
#                         overwrites the CPU build in target/release
#   target/cuda/build.log, target/cuda/clippy.log
# Idempotent and resumable: the wheels are installed once (a stamp names the pins), cargo
# builds incrementally, and an interrupted run picks up where it stopped.
#
# The binary links libcuda.so.1 (candle-core turns on cudarc's `dynamic-linking`), so it
# starts only where the NVIDIA driver is installed: without it even `--help` exits 127.
# The last step says whether this machine has the driver.
#
# CUDA 13.0 because cudarc 0.19's build script reads the toolkit's version from `nvcc
# --version` and knows 11.4 .. 13.4 (the newest wheels are 13.5), and PyPI's CUDA 12 wheels
# carry no nvcc. CUDA_COMPUTE_CAP (default 80: A100; 90 for H100) picks the kernels' target.
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
TOOLKIT="$TARGET/cuda-toolkit"
BUILD_DIR="$TARGET/cuda"
CLIPPY=1
ENV_ONLY=0
for arg in "$@"; do
    case "$arg" in
        --no-clippy) CLIPPY=0 ;;
        --env) ENV_ONLY=1 ;;
        -h | --help)
            sed -n '2,28p' "$0" | sed 's/^# \{0,1\}//'
            exit 0
            ;;
        *)
            echo "unknown argument $arg (--no-clippy, --env, --help)" >&2
            exit 2
            ;;
    esac
done

# CUDA 13.0 update 2, and the cuBLAS / cuRAND releases that came with it.
PINS=(
    nvidia-cuda-nvcc==13.0.88
    nvidia-nvvm==13.0.88
    nvidia-cuda-crt==13.0.88
    nvidia-cuda-runtime==13.0.96
    nvidia-cuda-cccl==13.0.85
    nvidia-cuda-nvrtc==13.0.88
    nvidia-cublas==13.1.0.3
    nvidia-curand==10.4.0.35
)

START=$SECONDS
step() { printf '[cuda-build %4ds] %s\n' "$((SECONDS - START))" "$*" >&2; }

# 1. The toolkit: a venv with the wheels.
STAMP="$TOOLKIT/.nest-pins"
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "${PINS[*]}" ]]; then
    step "installing the CUDA 13.0 wheels into $TOOLKIT"
    [[ -x "$TOOLKIT/bin/python" ]] || python3 -m venv "$TOOLKIT"
    "$TOOLKIT/bin/pip" install --quiet --no-input --disable-pip-version-check "${PINS[@]}"
    echo "${PINS[*]}" >"$STAMP"
else
    step "wheels already installed ($TOOLKIT)"
fi
CU="$("$TOOLKIT/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/nvidia/cu13"
[[ -x "$CU/bin/nvcc" ]] || {
    echo "no nvcc under $CU" >&2
    exit 1
}

# 2. The unversioned names the linker looks for (the wheels ship only lib*.so.N).
for so in "$CU"/lib/lib{cublas,cublasLt,curand,nvrtc,cudart}.so.*; do
    base="${so##*/}"
    case "$base" in *.alt.*) continue ;; esac
    ln -sfn "$base" "$CU/lib/${base%%.so.*}.so"
done

# 3. A link-time stub of the driver library: every cu* entry point that cudarc's driver
# bindings declare, as empty functions, with the real library's soname. It lives in
# lib/stubs, which cudarc's build script searches and LD_LIBRARY_PATH never names: at run
# time the binary loads the real libcuda.so.1 of the NVIDIA driver.
STUB="$CU/lib/stubs/libcuda.so"
if [[ ! -f "$STUB" ]]; then
    step "making the libcuda link stub"
    cargo fetch --locked --quiet
    CUDARC_VERSION="$(awk '/^name = "cudarc"$/ { getline; gsub(/[^0-9.]/, ""); print; exit }' Cargo.lock)"
    BINDINGS="$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/"cudarc-$CUDARC_VERSION"/src/driver/sys/mod.rs | head -n 1)"
    mkdir -p "$CU/lib/stubs"
    grep -oE '^pub unsafe fn cu[A-Za-z0-9_]+' "$BINDINGS" | sed -E 's/^pub unsafe fn (.*)$/void \1(void) {}/' |
        sort -u >"$CU/lib/stubs/libcuda.c"
    gcc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$STUB" "$CU/lib/stubs/libcuda.c"
    step "stub: $(wc -l <"$CU/lib/stubs/libcuda.c") symbols from cudarc $CUDARC_VERSION"
fi

export CUDA_HOME="$CU" CUDA_PATH="$CU"
export PATH="$CU/bin:$PATH"
export LD_LIBRARY_PATH="$CU/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-80}"
step "nvcc: $(nvcc --version | sed -n 4p), compute capability $CUDA_COMPUTE_CAP"
if [[ "$ENV_ONLY" == 1 ]]; then
    printf 'export CUDA_HOME=%q CUDA_PATH=%q PATH=%q LD_LIBRARY_PATH=%q CUDA_COMPUTE_CAP=%q\n' \
        "$CUDA_HOME" "$CUDA_PATH" "$PATH" "$LD_LIBRARY_PATH" "$CUDA_COMPUTE_CAP"
    exit 0
fi

# Our packages' warnings in a cargo log: the per-package summary line, and any diagnostic
# pointing into our source.
our_warnings() {
    grep -E '^warning: `(nest|nest-[a-z]+|xtask)` \(|^ *--> (crates|xtask|src|tests|benches)/' "$1" || true
}

# 4. The build.
mkdir -p "$BUILD_DIR"
export CARGO_TARGET_DIR="$BUILD_DIR"
step "cargo build --release -p xtask --features cuda (log: $BUILD_DIR/build.log)"
t0=$SECONDS
if ! cargo build --release --locked -p xtask --features cuda >"$BUILD_DIR/build.log" 2>&1; then
    tail -n 40 "$BUILD_DIR/build.log" >&2
    step "build FAILED after $((SECONDS - t0)) s"
    exit 1
fi
step "build done in $((SECONDS - t0)) s"
found="$(our_warnings "$BUILD_DIR/build.log")"
if [[ -n "$found" ]]; then
    echo "$found" >&2
    step "FAILED: warnings in our code (see $BUILD_DIR/build.log)"
    exit 1
fi
step "no warning in our code"

# 5. Clippy with the feature (xtask is the only crate with code behind it).
if [[ "$CLIPPY" == 1 ]]; then
    step "cargo clippy --release -p xtask --features cuda --all-targets -- -D warnings (log: $BUILD_DIR/clippy.log)"
    t0=$SECONDS
    if ! cargo clippy --release --locked -p xtask --features cuda --all-targets -- -D warnings \
        >"$BUILD_DIR/clippy.log" 2>&1; then
        tail -n 40 "$BUILD_DIR/clippy.log" >&2
        step "clippy FAILED after $((SECONDS - t0)) s"
        exit 1
    fi
    step "clippy clean in $((SECONDS - t0)) s"
fi

# 6. What the binary needs at start.
BIN="$BUILD_DIR/release/xtask"
# (grep reads all of ldd's output: with -q it could stop early, ldd would die of SIGPIPE and
# pipefail would take the wrong branch.)
if ldd "$BIN" | grep 'libcuda.so.1 => not found' >/dev/null; then
    step "$BIN links libcuda.so.1, which this machine lacks (no NVIDIA driver): it starts only where the driver is installed"
else
    "$BIN" --help >/dev/null
    step "$BIN starts here (--help)"
fi
step "done in $((SECONDS - START)) s"
