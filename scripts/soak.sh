#!/usr/bin/env bash
# Soak test (not in CI): the full balancer stack for 10 minutes (SOAK_S to change), driving
# and turning all the time, inside a private network namespace. Samples every process's
# resident memory every 10 s, then reports memory and loop-time statistics per minute from
# the samples and the logged status_t heartbeats, so that growth shows as a trend.
# Usage: bash scripts/soak.sh [OUT_DIR]       (as root)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/deps.sh
cargo build --release --quiet --bin spine
SOAK_S=${SOAK_S:-600}
OUT=${1:-runs/soak-$(date -u +%Y%m%d-%H%M%S)}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
# a plan of about 30 s, repeated to fill the run
cycle="drive:1.0,stand:4,turn:1.57,stand:4,drive:-1.0,stand:4,turn:-1.57,stand:4"
plan="stand:3"
for _ in $(seq 1 $((SOAK_S / 30 + 1))); do plan="$plan,$cycle"; done
cat > "$OUT/soak.toml" <<TOML
name = "soak"
robot = "balancer"
duration_s = $SOAK_S
[[process]]
name = "logger"
args = ["logger", "--out", "{run}/run.lcmlog", "--append", "--robot", "balancer"]
start_delay_s = 0.3
respawn = true
[[process]]
name = "driver"
args = ["driver", "sim", "--robot", "balancer", "--q0", "0,0.1,0.1,0"]
respawn = true
rt_priority = 50
[[process]]
name = "controller"
args = ["controller", "lqr_derived", "--robot", "balancer"]
respawn = true
rt_priority = 50
[[process]]
name = "brain"
args = ["brain", "--robot", "balancer", "--scenario", "$plan"]
respawn = true
TOML
SPINE=$PWD/target/release/spine
unshare -n -- sh -c 'ip link set lo up && ip link set lo multicast on &&
    ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"' \
    "$SPINE" launch "$OUT/soak.toml" --run-folder "$OUT/run" > "$OUT/launch.log" 2>&1 &
LAUNCH=$!
echo "soak: ${SOAK_S} s, output in $OUT"
: > "$OUT/rss.tsv"
soak_start=$(date +%s)
# progress on stderr: a line a minute (in place every 10 s on a terminal)
if [ -t 2 ]; then soak_tty=1; else soak_tty=0; fi
while kill -0 $LAUNCH 2>/dev/null; do
    now=$(date +%s)
    el=$((now - soak_start))
    if ((soak_tty)); then
        printf '\rsoak: %d of %d s' "$el" "$SOAK_S" >&2
    elif ((el % 60 < 10)); then
        echo "soak: ${el} of ${SOAK_S} s" >&2
    fi
    for pid in $(pgrep -f "$SPINE (driver|controller|brain|logger)" || true); do
        role=$(tr '\0' ' ' < /proc/$pid/cmdline 2>/dev/null | awk '{print $2}')
        rss=$(awk '/VmRSS/ {print $2}' /proc/$pid/status 2>/dev/null || echo 0)
        [ -n "$role" ] && printf '%s\t%s\t%s\n' "$now" "$role" "$rss" >> "$OUT/rss.tsv"
    done
    sleep 10
done
wait $LAUNCH || true
((soak_tty)) && echo >&2
echo "soak: stack done after $(( $(date +%s) - soak_start )) s; summarising" >&2
"$SPINE" log dump "$OUT/run/run.lcmlog" --channel 'BALANCER/STATUS/.*' -o "$OUT/status.jsonl" || true
python3 - "$OUT" <<'PY'
import json, sys, collections
out = sys.argv[1]
rss = collections.defaultdict(list)
for line in open(f"{out}/rss.tsv"):
    t, role, kb = line.split()
    rss[role].append((int(t), int(kb)))
print("resident memory (KiB) per role, first and last sample, and the largest:")
for role, v in sorted(rss.items()):
    print(f"  {role:<11} first {v[0][1]:>7}  last {v[-1][1]:>7}  max {max(k for _, k in v):>7}  ({len(v)} samples)")
per = collections.defaultdict(lambda: collections.defaultdict(list))
t0 = None
for line in open(f"{out}/status.jsonl"):
    e = json.loads(line); d = e.get("data") or {}
    if not d or "role" not in d: continue
    t0 = t0 or d["utime"]
    minute = int((d["utime"] - t0) / 60e6)
    c = dict(zip(d["counter_names"], d["counter_values"]))
    per[d["role"]][minute].append((d, c))
print("per minute: driver period mean / max jitter / max compute (us), rtt p99 (us); controller compute max (us)")
for m in sorted(per["driver"]):
    ds = per["driver"][m]
    cs = per["controller"].get(m, [])
    print(f"  min {m:>2}: driver {sum(d['loop_period_us'] for d,_ in ds)/len(ds):8.1f} {max(d['loop_jitter_us'] for d,_ in ds):8.1f} "
          f"{max(d['compute_us_max'] for d,_ in ds):8.1f}  rtt p99 {max(c.get('rtt_p99_us',0) for _,c in ds):6}  "
          f"controller {max((d['compute_us_max'] for d,_ in cs), default=0):8.1f}  "
          f"watchdog trips {ds[-1][1].get('watchdog_trips',0)}")
PY
