"""Build hook: installing the package builds the C parts the bench itself needs.

The userspace SocketCAN (hub + LD_PRELOAD library, in bench/vcan/), the
lockstep time preload and the world kernels (bench/world/, loaded with ctypes)
are not Python extensions, so each is built with its own Makefile before the
Python files are collected. This runs for both wheel and editable installs.
"""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildWithNative(build_py):
    def run(self) -> None:
        vcan = HERE / "bench" / "vcan"
        if (vcan / "Makefile").exists():
            subprocess.run(["make", "-C", str(vcan)], check=True)
        lockstep = HERE / "bench" / "lockstep"  # the time preload (libhiltime.so)
        if (lockstep / "Makefile").exists():
            subprocess.run(["make", "-C", str(lockstep)], check=True)
        world = HERE / "bench" / "world"  # the clearance and sonar kernels (libworldkernel.so)
        if (world / "Makefile").exists():
            subprocess.run(["make", "-C", str(world)], check=True)
        super().run()


setup(cmdclass={"build_py": BuildWithNative})
