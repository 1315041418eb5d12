#!/usr/bin/env bash
# Installs the Debian packages the tests use beyond the Rust and Python toolchains: iproute2
# (`ip netns`, veth pairs) and nftables (`nft`, packet loss) for tests/two_hosts.rs, the cell
# split across two network namespaces. Only as root (that test needs root anyway); elsewhere it
# says what it would install and does nothing. A no-op when both are there.
set -euo pipefail

need=()
command -v ip >/dev/null 2>&1 || need+=(iproute2)
command -v nft >/dev/null 2>&1 || need+=(nftables)
if [ ${#need[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" != 0 ]; then
    echo "[setup-system] not root: not installing ${need[*]} (tests/two_hosts.rs will not run)"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "[setup-system] no apt-get: install ${need[*]} by hand for tests/two_hosts.rs" >&2
    exit 1
fi
echo "[setup-system] installing ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get install -y --no-install-recommends "${need[@]}" \
    || { apt-get update && apt-get install -y --no-install-recommends "${need[@]}"; }
