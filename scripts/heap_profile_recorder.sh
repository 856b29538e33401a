#!/bin/sh
# Heap profile of the recorder next to the real-time loop at 1 kHz (the soak's set-up),
# inside a private network namespace with only loopback. The recorder runs under
# heaptrack (Debian package `heaptrack`) and is SIGKILLed after SECONDS, so the profile's
# "leaked" memory is what the recorder held at that moment; compare two lengths to see
# what grows (docs/benchmarks.md, "Soak").
#
#   scripts/heap_profile_recorder.sh SECONDS OUT_DIR [recorder -p name:=value ...]
#   heaptrack_print -f OUT_DIR/rec.zst -F OUT_DIR/stacks.txt --flamegraph-cost-type leaked
#
# Needs `cargo build --release -p launch_scripts --bin brake_launch` first.
set -eu
if [ "${BRAKE_IN_NETNS:-}" != 1 ]; then
    exec unshare -n sh -c "ip link set lo up; ip link set lo multicast on; \
        ip route add 224.0.0.0/4 dev lo; BRAKE_IN_NETNS=1 exec sh '$0' $*"
fi
SECS=$1; D=$2; shift 2
B=$(cd "$(dirname "$0")/.." && pwd)/target/release/brake_launch
command -v heaptrack >/dev/null || { echo "heaptrack not found (apt-get install heaptrack)" >&2; exit 2; }
rm -rf "$D"; mkdir -p "$D"
cat > "$D/scenario.yaml" <<'Y'
name: soak
duration: 3600.0
demand: {sinusoid: {offset: 1570.796, amplitude: 300.0, frequency: 0.5}}
friction:
  random_walk: {initial: 0.38, sigma: 0.05, sample_period: 0.01, min: 0.3, max: 0.42, seed: 2026}
Y
RT="-p node.mode:=real_time -p integration.step:=0.001 -p integration.substeps:=20"
heaptrack -o "$D/rec" "$B" node brake_recorder --ros-args -p output:="$D/bag" "$@" \
    > "$D/rec.out" 2> "$D/rec.log" &
sleep 3
"$B" node brake_plant_sim --ros-args $RT 2> "$D/plant.log" &
"$B" node brake_controller --ros-args $RT 2> "$D/controller.log" &
"$B" node brake_disturbance --ros-args -p mode:=real_time -p scenario:="$D/scenario.yaml" \
    -p publish_rate:=1000.0 2> "$D/disturbance.log" &
sleep "$SECS"
REC=$(ps -eo pid,args | grep "[b]rake_launch node brake_recorder" | grep -v heaptrack | awk '{print $1}')
grep VmRSS "/proc/$REC/status" > "$D/rss.txt"
kill -9 "$REC"
sleep 5
pkill -f "brake_launch node brake_" || true
rm -rf "$D/bag"
echo "profile: $D/rec.zst ($(cat "$D/rss.txt"))"
