#!/usr/bin/env bash
# Installs what building clothfit needs and is missing, on Debian or Ubuntu.
# Safe to run again: it only installs what is not there.
set -euo pipefail

need_apt=()
command -v cc >/dev/null 2>&1 || need_apt+=(build-essential)
command -v pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
command -v cargo >/dev/null 2>&1 || need_apt+=(cargo rustc)
# The font the result plots are drawn in.
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || need_apt+=(fonts-dejavu-core)
# The tracking crate binds OpenCV; its bindings are generated with libclang.
pkg-config --exists opencv4 2>/dev/null || need_apt+=(libopencv-dev)
command -v clang >/dev/null 2>&1 || need_apt+=(clang)
compgen -G "/usr/lib/llvm-*/lib/libclang.so*" >/dev/null || need_apt+=(libclang-dev)

if ((${#need_apt[@]})); then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
    echo "setup: installing ${need_apt[*]}" >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# The workspace needs a recent toolchain (see rust-version in Cargo.toml).
required="1.90"
have="$(rustc --version | awk '{print $2}')"
if [ "$(printf '%s\n%s\n' "$required" "$have" | sort -V | head -n1)" != "$required" ]; then
    echo "setup: rustc $have is older than $required; install a newer toolchain (e.g. rustup)" >&2
    exit 1
fi
