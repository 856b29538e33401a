#!/bin/sh
# Installs iptables, which the network-fault tests (brake_test_kit::netfault) use inside
# their own network namespaces: this kernel has no sch_netem. Idempotent; needs root.
set -eu
if command -v iptables >/dev/null 2>&1; then
    echo "iptables present: $(iptables --version)"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "iptables is missing and apt-get is not available: install iptables by hand" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq iptables
iptables --version
