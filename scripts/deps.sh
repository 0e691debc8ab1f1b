#!/usr/bin/env bash
# Installs what spine needs on a fresh Debian machine (as root), skipping what is present.
# Sourced by scripts/run-stack.sh and scripts/test.sh.
set -euo pipefail

# liblcm-java, libjchart2d-java and a JDK: scripts/lcm-spy.sh and its test; valgrind:
# the datagram fuzzer's memory check (tests/it/guard.rs); g++: libfuzzer-sys compiles
# libFuzzer when tests/it/pure_crates.rs builds the fuzz targets
SPINE_DEBS=(liblcm-dev liblcm-bin libglib2.0-dev libclang-dev pkg-config g++
            iproute2 nftables util-linux python3 fonts-dejavu-core procps
            liblcm-java libjchart2d-java openjdk-17-jdk-headless valgrind)

missing=()
for p in "${SPINE_DEBS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    echo "spine: installing missing Debian packages: ${missing[*]}" >&2
    if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null 2>&1; then
    if [ -x "$HOME/.cargo/bin/cargo" ]; then
        export PATH="$HOME/.cargo/bin:$PATH"
    else
        echo "spine: cargo not found; install a Rust toolchain (rustup) first" >&2
        exit 1
    fi
fi

# pinocchio (PyPI `pin`) and example-robot-data's URDFs, which the dynamics checks compare
# against (tests/it/dynamics.rs); a venv under target/, made when missing (about 1 GB)
spine_rbd_venv() {
    local venv=target/py-rbd
    if ! "$venv/bin/python" -c "import pinocchio" >/dev/null 2>&1; then
        echo "spine: installing pinocchio and example-robot-data into $venv" >&2
        python3 -m venv "$venv"
        "$venv/bin/pip" install -q pin example-robot-data
    fi
}

# npm's @foxglove/ws-protocol (FoxgloveClient) and ws, the clients of the Foxglove bridge's
# tests (tests/it/foxglove.rs, tests/js/); under target/, made when missing (about 1 MB).
# Installed here, outside the tests' network namespaces, which have no route to npm.
spine_npm_fox() {
    local prefix=target/npm-fox
    if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
        echo "spine: installing nodejs and npm" >&2
        if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm >/dev/null
    fi
    if ! NODE_PATH="$prefix/node_modules" node -e "require('@foxglove/ws-protocol'); require('ws')" >/dev/null 2>&1; then
        echo "spine: installing @foxglove/ws-protocol and ws into $prefix" >&2
        npm install --no-audit --no-fund --silent --prefix "$prefix" "@foxglove/ws-protocol@^0.8" "ws@^8"
    fi
}

# the MCAP export checks (tests/it/mcap.rs): PyPI's mcap and jsonschema in a venv, npm's
# @mcap/core and @foxglove/wasm-zstd under target/, made when missing
spine_mcap_tools() {
    local venv=target/py-mcap
    if ! "$venv/bin/python" -c "import mcap.reader, jsonschema" >/dev/null 2>&1; then
        echo "spine: installing mcap and jsonschema into $venv" >&2
        python3 -m venv "$venv"
        "$venv/bin/pip" install -q mcap jsonschema
    fi
    if [ ! -f target/npm-mcap/node_modules/@mcap/core/package.json ] ||
       [ ! -f target/npm-mcap/node_modules/@foxglove/wasm-zstd/package.json ]; then
        if ! command -v npm >/dev/null 2>&1; then
            echo "spine: installing nodejs and npm (for @mcap/core)" >&2
            if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
            $SUDO apt-get update -qq
            DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm >/dev/null
        fi
        echo "spine: installing @mcap/core and @foxglove/wasm-zstd into target/npm-mcap" >&2
        mkdir -p target/npm-mcap
        npm install --no-audit --no-fund --prefix target/npm-mcap @mcap/core @foxglove/wasm-zstd >/dev/null
    fi
}
