"""Build hook: building the package builds every C part it ships.

The userspace SocketCAN (hub + LD_PRELOAD library), the lockstep time
preload, the world kernels, the chair FMU and the reference controller are
not Python extensions, so the top Makefile's `package-native` target builds
them and copies the FMU and the controller into `src/hilbench/data/` before
the Python files are collected. This runs for wheel and editable installs.
"""

import subprocess
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildWithNative(build_py):
    def run(self) -> None:
        subprocess.run(["make", "-C", str(HERE), "package-native", f"PYTHON={sys.executable}"],
                       check=True)
        super().run()


class NativeDistribution(Distribution):
    """The wheel carries compiled programs and libraries: a platform wheel, not py3-none-any."""

    def has_ext_modules(self) -> bool:
        return True


setup(cmdclass={"build_py": BuildWithNative}, distclass=NativeDistribution)
