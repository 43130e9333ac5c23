"""Network security of split runs: the lab's certificates, Zenoh mTLS and access control,
and the rule that plaintext endpoints stay on loopback (README.md in this folder)."""
