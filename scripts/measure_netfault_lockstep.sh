#!/bin/sh
# Lockstep under network faults (brake_test_kit::netfault, iptables and NFQUEUE queue
# programs in the test's own namespace): prints each fault's UDP probe, wall time, steps/s,
# resends and the wall time per step relative to the clean run of the same test. Figures go
# to docs/fail_safe.md.
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup_netfault_tools.sh >/dev/null
for t in network_faults network_delay; do
    cargo test -p brake_plant_sim_node --test it "$t" -- --nocapture --test-threads=1 2>&1 |
        grep -E 'probe|no fault|loss [0-9]|delay 2|reordering 10|steps equal|x the clean|gaps|partition|test result'
done
