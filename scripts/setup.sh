#!/usr/bin/env bash
# Set-up for a fresh machine: Debian packages the tests use, the Python
# package (which builds the userspace CAN), and every C part.
set -euo pipefail
cd "$(dirname "$0")/.."

# can-utils: real candump/cansend in tests; gcc-avr/avr-libc: the ATmega2560
# builds; clang + compiler-rt: libFuzzer for the firmware input paths;
# chromium: the headless check of report.html; libsimavr-dev: runs the
# ultrasonic Arduino image on a simulated ATmega2560 in tests; clang-format:
# the one C style (.clang-format, tests/test_c_style.py).
APT_PACKAGES=(can-utils gcc-avr avr-libc clang libclang-rt-14-dev clang-format chromium libsimavr-dev)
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

# The guest kernel for the tests that need kernel CAN where this kernel has none
# (tests/guestvm.py): QEMU, a static busybox for its initramfs, depmod, and
# Debian's own kernel -- unpacked into build/guest-kernel, not installed, so
# nothing in /boot or /lib/modules changes and no initramfs hook runs.
GUEST_PACKAGES=(qemu-system-x86 busybox-static kmod)
if [ ! -d /proc/sys/net/can ] && ! grep -qw can /proc/modules 2>/dev/null; then
  missing=()
  for p in "${GUEST_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  kernel_root=build/guest-kernel
  if [ "$(id -u)" = 0 ]; then
    if [ ${#missing[@]} -gt 0 ]; then
      echo "setup: installing ${missing[*]} (the guest kernel for the kernel-CAN tests)"
      apt-get -o DPkg::Lock::Timeout=600 update -qq
      DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq \
        --no-install-recommends "${missing[@]}"
    fi
    if ! ls "$kernel_root"/boot/vmlinuz-* >/dev/null 2>&1; then
      image=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-/ {print $2; exit}')
      echo "setup: unpacking $image into $kernel_root"
      tmp=$(mktemp -d) && chmod 755 "$tmp"  # apt downloads as its own user
      (cd "$tmp" && apt-get download -qq "$image")
      mkdir -p "$kernel_root"
      dpkg-deb -x "$tmp"/*.deb "$kernel_root"
      rm -rf "$tmp"
      depmod -b "$kernel_root" "${image#linux-image-}"
    fi
  elif [ ${#missing[@]} -gt 0 ] || ! ls "$kernel_root"/boot/vmlinuz-* >/dev/null 2>&1; then
    echo "setup: no guest kernel (run as root to get one); the kernel-CAN tests will skip" >&2
  fi
fi

python3 -m pip install -q -e '.[test]'
# The package's bytecode, written once: the editable install runs src/ as it is, and where
# PYTHONDONTWRITEBYTECODE is set every `hilbench` start would compile all of it again
# (Python still reads a .pyc then; it only writes none). A source edited later is compiled
# again in memory when imported (its .pyc records the source's size and time), never run stale.
python3 -m compileall -q src
make all
