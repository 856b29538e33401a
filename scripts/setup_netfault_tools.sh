#!/bin/sh
# Installs iptables, which the network-fault tests (brake_test_kit::netfault) use inside
# their own network namespaces: this kernel has no sch_netem. Idempotent; needs root.
exec sh "$(dirname "$0")/install_debian_tool.sh" iptables iptables
