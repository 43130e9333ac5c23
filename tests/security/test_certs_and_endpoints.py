"""`hilbench certs` and the refusal of plaintext endpoints off loopback."""

from __future__ import annotations

import stat

from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import NameOID
from split_helpers import free_port, results
from support import hilbench

from hilbench.scenario import BUILTIN_DIR

AHEAD = BUILTIN_DIR / "safety" / "ahead.toml"


def _cn(path) -> str:
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def test_certs_makes_a_ca_and_one_certificate_per_role(tmp_path) -> None:
    proc = hilbench("certs", str(tmp_path / "lab"), "--observer")
    assert proc.returncode == 0, proc.stderr
    assert "PRIVATE KEY" not in proc.stdout + proc.stderr
    lab = tmp_path / "lab"
    roles = ["hilbench-runner", "hilbench-node-plant", "hilbench-node-driver",
             "hilbench-node-world", "hilbench-observer"]
    ca = x509.load_pem_x509_certificate((lab / "ca.pem").read_bytes())
    for role in roles:
        assert _cn(lab / f"{role}.pem") == role
        cert = x509.load_pem_x509_certificate((lab / f"{role}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        assert stat.S_IMODE((lab / f"{role}.key").stat().st_mode) == 0o600
    assert stat.S_IMODE((lab / "ca.key").stat().st_mode) == 0o600
    # A second call issues with the same CA rather than replacing it.
    again = hilbench("certs", str(lab), "--node", "plant")
    assert again.returncode == 0 and "using the CA already" in again.stdout
    assert (lab / "ca.pem").read_bytes() == ca.public_bytes(Encoding.PEM)


def test_plaintext_listen_on_every_interface_exits_2(tmp_path) -> None:
    run = hilbench("run", str(AHEAD), "--out", str(tmp_path / "o"),
                   "--zenoh-listen", "tcp/0.0.0.0:7447")
    assert run.returncode == 2
    assert "tcp/0.0.0.0:7447" in run.stderr and "--insecure-network" in run.stderr
    assert "--tls" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "o" / "runs").exists()
    node = hilbench("node", "plant", "--scenario", str(AHEAD), "--run-id", "x",
                    "--connect", "tcp/10.231.9.1:7447")
    assert node.returncode == 2 and "tcp/10.231.9.1:7447" in node.stderr


def test_tls_endpoints_need_certificates_and_tls_allows_no_plaintext(tmp_path) -> None:
    no_dir = hilbench("run", str(AHEAD), "--zenoh-listen", "tls/0.0.0.0:7447")
    assert no_dir.returncode == 2 and "needs --tls DIR" in no_dir.stderr
    empty = hilbench("run", str(AHEAD), "--zenoh-listen", "tls/0.0.0.0:7447",
                     "--tls", str(tmp_path))
    assert empty.returncode == 2 and "hilbench-runner.pem" in empty.stderr
    mixed = hilbench("run", str(AHEAD), "--zenoh-listen", "tcp/127.0.0.1:7447",
                     "--tls", str(tmp_path))
    assert mixed.returncode == 2 and "must be tls/" in mixed.stderr


def test_insecure_network_is_allowed_and_recorded(bench_built, tmp_path) -> None:
    out = tmp_path / "o"
    ep = f"tcp/0.0.0.0:{free_port()}"
    proc = hilbench("run", str(BUILTIN_DIR / "basic" / "open_space.toml"), "--clock",
                    "lockstep", "--out", str(out), "--zenoh-listen", ep, "--insecure-network")
    assert proc.returncode == 0, proc.stderr
    (run,) = results(out)
    assert run["network"] == {"tls": False, "insecure_network": True, "listen": [ep],
                              "connect": []}
