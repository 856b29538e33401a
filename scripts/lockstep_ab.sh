#!/bin/sh
# Usage: scripts/lockstep_ab.sh BEFORE_DIR AFTER_DIR [ROUNDS]
# Lockstep steps per second of two builds side by side: BEFORE_DIR and AFTER_DIR each
# hold a brake_plant_sim and a brake_controller (e.g. target/release of two checkouts).
# Each round runs 40 000 steps at the 0.5 ms exchange of the dds_loop bench with one
# build, then with the other, in a private network namespace with only loopback (so DDS
# discovery cannot leave the machine). The rate is 40 000 over the time between the
# plant's "plant running" and "plant finished" log lines. Needs root (unshare -n).
set -eu
if [ $# -lt 2 ]; then
    echo "usage: $0 BEFORE_DIR AFTER_DIR [ROUNDS]" >&2
    exit 2
fi
if [ "${BRAKE_AB_IN_NETNS:-}" != 1 ]; then
    exec unshare -n env BRAKE_AB_IN_NETNS=1 sh "$0" "$@"
fi
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
logs=$(mktemp -d)
args="--ros-args -p integration.step:=0.0005 -p integration.substeps:=10"
run() {
    "$1/brake_controller" $args > "$logs/controller_$2.log" 2>&1 &
    c=$!
    "$1/brake_plant_sim" $args -p node.duration:=20 > "$logs/plant_$2.log" 2>&1
    kill $c
    wait $c 2>/dev/null || true
    python3 - "$logs/plant_$2.log" "$2" <<'PY'
import datetime, re, sys
t = {}
for line in open(sys.argv[1]):
    m = re.match(r"(\S+Z)\s+INFO (plant running|plant finished)", line)
    if m:
        t[m.group(2)] = datetime.datetime.fromisoformat(m.group(1).replace("Z", "+00:00"))
if len(t) < 2:
    sys.exit(f"{sys.argv[2]}: the plant did not run to its end ({sys.argv[1]})")
d = (t["plant finished"] - t["plant running"]).total_seconds()
print(f"{sys.argv[2]}: 40000 steps in {d:.2f} s = {40000 / d:.0f} steps/s")
PY
}
i=1
while [ $i -le "${3:-3}" ]; do
    run "$1" "before_$i"
    run "$2" "after_$i"
    i=$((i + 1))
done
echo "logs in $logs"
