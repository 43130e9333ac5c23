"""Whether this machine's CPU is emulated: there, real time is neither kept nor judged.

Under QEMU's TCG every guest instruction is translated: the bench runs
many times slower than the clock it paces itself by, so lateness figures
say nothing about the DUT or the bench. QEMU's `-cpu max` under TCG
names itself in /proc/cpuinfo: "QEMU TCG CPU version ...".
"""

from __future__ import annotations

from pathlib import Path

TCG_MODEL = "QEMU TCG CPU"
_CPUINFO = Path("/proc/cpuinfo")


def emulated_cpu() -> str | None:
    """Why real-time timing cannot be judged on this CPU (an emulated one), or None."""
    try:
        text = _CPUINFO.read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("model name") and TCG_MODEL in line:
            model = line.split(":", 1)[1].strip()
            return f"emulated CPU ({model}): its timing is the emulator's, not a machine's"
    return None
