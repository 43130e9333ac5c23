"""Userspace SocketCAN: a hub process, an LD_PRELOAD library and a python-can plugin.

Entry points: `hilbench.vcan.namespace.VcanNamespace` (interfaces in a private
namespace), `hilbench.vcan.backend.open_can` (kernel vcan where available,
userspace otherwise) and the python-can interface ``hilvcan``.
"""
