#!/bin/sh
# Runs a command (the test suite) in a network namespace that holds only loopback, when this machine
# allows one (root: CI and the development machines), so no DDS or Ray packet can reach another
# address; elsewhere it runs the command as it is, on the loopback-only DDS configurations, and says so.
# The DDS tests check that they are inside one (tests/conftest.py: require_loopback_only).
if [ "${TRAILER_TWIN_NETNS:-}" = 1 ]; then
    exec "$@"
fi
if unshare -n true 2>/dev/null && command -v ip >/dev/null 2>&1; then
    exec unshare -n sh -c 'ip link set lo up && TRAILER_TWIN_NETNS=1 exec "$@"' sh "$@"
fi
echo "loopback_netns: no network namespace here (needs root and iproute2); DDS stays on its loopback-only configuration" >&2
TRAILER_TWIN_NETNS=0 exec "$@"
