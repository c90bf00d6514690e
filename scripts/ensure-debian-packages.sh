#!/usr/bin/env bash
# Install the Debian packages the renderer (OSMesa) and the page tests (chromium-headless-shell:
# WebGL2 through its bundled SwiftShader; a font comes with its fontconfig) need, once.
# Idempotent and quick when they are already there. Runs apt-get as root, or through sudo
# when not root.
set -euo pipefail
missing=()
for pkg in "$@"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
echo "installing Debian packages: ${missing[*]}" >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
