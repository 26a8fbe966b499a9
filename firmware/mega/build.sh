#!/usr/bin/env bash
# Builds the ATmega2560 firmware (tankerino-mega) with Debian's rustc-web
# toolchain (Rust 1.96 with the avr-none target; core built from
# rust-web-src under RUSTC_BOOTSTRAP=1) and avr-gcc as the linker.
# Installs what it needs with apt-get when missing (as root), prints the
# flash size and static RAM (avr-size), and prints the ELF's path as its
# last line.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"

. "$here/packages.sh"
ensure_packages build.sh rustc-web cargo-web rust-web-src gcc-avr avr-libc binutils-avr

# Debian's toolchain, not rustup's proxies (the host's 1.95 has no AVR
# target): rustc-web and cargo-web install /usr/bin/rustc and /usr/bin/cargo.
export RUSTC=/usr/bin/rustc
export RUSTDOC=/usr/bin/rustdoc
export RUSTC_BOOTSTRAP=1
export PATH="/usr/bin:$PATH"
unset RUSTUP_TOOLCHAIN
cd "$here"
# Not --locked: the firmware core and the crates it shares with the host
# are path dependencies that may gain a dependency; Cargo.lock keeps the
# rest as it was.
nice -n 10 /usr/bin/cargo build --release --target avr-none -Zbuild-std=core >&2

elf="$here/target/avr-none/release/tankerino-mega.elf"
# The Intel HEX image avrdude flashes (deploy/README.md), beside the ELF.
avr-objcopy -O ihex -R .eeprom "$elf" "${elf%.elf}.hex"
read -r text data bss _ < <(avr-size "$elf" | tail -n 1)
flash=$((text + data))
ram=$((data + bss))
echo "flash: $flash bytes of 262144 (text $text + data $data)" >&2
echo "static RAM: $ram bytes of 8192 (data $data + bss $bss)" >&2
avr-size "$elf" >&2
echo "$elf"
