#!/bin/sh
# Usage: install_debian_tool.sh COMMAND PACKAGE
# Installs the Debian PACKAGE that provides COMMAND when COMMAND is missing: the tools the
# tests and benchmarks use besides cargo (iptables for the network-fault tests,
# cyclonedds-tools' ddsperf as the peer of the DDS benchmark). Idempotent; needs root and
# the package mirror, so run it outside any private network namespace.
set -eu
if [ $# -ne 2 ]; then
    echo "usage: $0 COMMAND PACKAGE" >&2
    exit 2
fi
cmd=$1
pkg=$2
if command -v "$cmd" >/dev/null 2>&1; then
    echo "$cmd present ($(command -v "$cmd"))"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "$cmd is missing and apt-get is not available: install the package $pkg by hand" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq "$pkg"
command -v "$cmd" >/dev/null 2>&1 || { echo "$pkg installed but $cmd is still missing" >&2; exit 1; }
echo "$cmd installed from $pkg ($(command -v "$cmd"))"
