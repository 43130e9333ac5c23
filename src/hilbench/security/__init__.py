"""Network security of split runs: the lab's certificates, Zenoh mTLS and access control,
and the rule that plaintext endpoints stay on loopback (README.md in this folder).

The default the command line shows lives here, without imports, so `hilbench --help`
stays quick.
"""

#: Days a role certificate is valid unless `hilbench certs --days` says otherwise.
DEFAULT_DAYS = 365
