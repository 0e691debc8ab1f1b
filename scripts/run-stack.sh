#!/usr/bin/env bash
# The main job: the simulated balancer stack as separate processes over LCM (driver,
# LQR controller, brain, logger), for about 10 s, then a summary and figures.
# Installs what is missing and builds in release mode first. Extra arguments go to
# `spine launch` (for example --duration-s 30). SPINE_SIGNED=1 runs the same stack with
# signed command channels (launch/balancer-signed.toml, SECURITY.md), with fresh keys.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/deps.sh
cargo build --release --quiet --bin spine
SPINE=target/release/spine
LAUNCH=${SPINE_LAUNCH:-launch/balancer.toml}
if [ "${SPINE_SIGNED:-0}" = 1 ]; then
    LAUNCH=${SPINE_LAUNCH:-launch/balancer-signed.toml}
    RUN="runs/balancer-signed-$(date -u +%Y%m%dT%H%M%SZ)"
    mkdir -p "$RUN/keys"
    for role in driver controller brain operator; do
        "$SPINE" keys generate --role "$role" --out "$RUN/keys/$role.key"
    done
    set -- --run-folder "$RUN" "$@"
fi
if [ "$(id -u)" -eq 0 ] && command -v unshare >/dev/null; then
    # A private network namespace: nothing leaves it, and multicast works on its lo.
    exec unshare -n -- sh -c 'ip link set lo up && ip link set lo multicast on &&
        ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"' "$SPINE" launch "$LAUNCH" "$@"
else
    # LCM's default ttl=0 keeps the traffic on this host.
    exec "$SPINE" launch "$LAUNCH" "$@"
fi
