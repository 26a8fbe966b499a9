#!/usr/bin/env bash
# Installs Tankerino on the robot's Raspberry Pi (run as root, from the
# project's root): the binary, the systemd unit, the udev rule, the
# configuration (kept if present), a system user, and the data directory.
#
#   deploy/install.sh [path/to/tankerino]
#
# The binary defaults to target/aarch64-unknown-linux-gnu/release/tankerino
# (cross-built, see deploy/README.md), else target/release/tankerino.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$(id -u)" -ne 0 ]; then
  echo "install.sh: run as root" >&2
  exit 2
fi
bin=${1:-}
if [ -z "$bin" ]; then
  for b in target/aarch64-unknown-linux-gnu/release/tankerino target/release/tankerino; do
    if [ -x "$b" ]; then bin=$b; break; fi
  done
fi
if [ -z "$bin" ] || [ ! -x "$bin" ]; then
  echo "install.sh: no tankerino binary found; build it first (cargo build --release)" >&2
  exit 2
fi

id -u tankerino >/dev/null 2>&1 || useradd --system --home-dir /var/lib/tankerino --shell /usr/sbin/nologin --groups dialout,video tankerino
install -D -m 0755 "$bin" /usr/local/bin/tankerino
install -D -m 0644 deploy/tankerino.service /etc/systemd/system/tankerino.service
install -D -m 0644 deploy/99-tankerino.rules /etc/udev/rules.d/99-tankerino.rules
install -D -m 0644 deploy/README.md /usr/local/share/doc/tankerino/README.md
if [ ! -e /etc/tankerino/tankerino.toml ]; then
  install -D -m 0644 deploy/tankerino.toml /etc/tankerino/tankerino.toml
else
  echo "install.sh: keeping the existing /etc/tankerino/tankerino.toml"
fi
install -d -o tankerino -g tankerino -m 0750 /var/lib/tankerino /var/lib/tankerino/maps

udevadm control --reload-rules
udevadm trigger --subsystem-match=tty
systemctl daemon-reload
systemctl enable tankerino.service
echo "Installed. Put the lawn's map at the path /etc/tankerino/tankerino.toml names, then:"
echo "  systemctl start tankerino && journalctl -u tankerino -f   # shows the dashboard's login link"
