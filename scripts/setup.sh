#!/usr/bin/env bash
# Set-up for a fresh machine: Debian packages the tests use, the Python
# package (which builds the userspace CAN), and every C part.
set -euo pipefail
cd "$(dirname "$0")/.."

# can-utils: real candump/cansend in tests; gcc-avr/avr-libc: the ATmega2560
# builds; clang + compiler-rt: libFuzzer for the firmware input paths;
# chromium: the headless check of report.html; libsimavr-dev: runs the
# ultrasonic Arduino image on a simulated ATmega2560 in tests.
APT_PACKAGES=(can-utils gcc-avr avr-libc clang libclang-rt-14-dev chromium libsimavr-dev)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    echo "setup: installing ${missing[*]}"
    apt-get -o DPkg::Lock::Timeout=600 update -qq
    DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq "${missing[@]}"
  else
    echo "setup: missing Debian packages ${missing[*]} (run as root or install them)" >&2
  fi
fi

python3 -m pip install -q -e '.[test]'
make all
