"""`--scheduler tls://` with real certificates: a throw-away CA signs the scheduler's, the
worker's and the client's certificates (openssl, in tmp_path); a real `dask scheduler
--protocol tls` and `dask worker` with theirs run the basin, and it gives the pool's result
files byte for byte."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("distributed")
from test_cluster_identity import BASIN, Cluster, _assert_same_basin, _pool_basin
from maxloop.host.cli import main

OPENSSL = shutil.which("openssl")


def _certificates(tmp: Path) -> dict[str, list[str]]:
    """A CA and one certificate per party (CN and subjectAltName 127.0.0.1), signed by it;
    returns each party's --tls-ca-file/--tls-cert/--tls-key options."""
    def run(*argv: str) -> None:
        subprocess.run([OPENSSL, *argv], cwd=tmp, check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=maxloop test CA",
        "-keyout", "ca.key", "-out", "ca.pem")
    (tmp / "san.cnf").write_text("subjectAltName = IP:127.0.0.1\n")
    options = {}
    for who in ("scheduler", "worker", "client"):
        run("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1",
            "-keyout", f"{who}.key", "-out", f"{who}.csr")
        run("x509", "-req", "-in", f"{who}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
            "-days", "1", "-extfile", "san.cnf", "-out", f"{who}.pem")
        options[who] = ["--tls-ca-file", str(tmp / "ca.pem"), "--tls-cert", str(tmp / f"{who}.pem"),
                        "--tls-key", str(tmp / f"{who}.key")]
    return options


@pytest.mark.skipif(OPENSSL is None, reason="openssl is not installed: it makes the test's certificates")
def test_a_basin_over_tls_with_real_certificates_is_the_pools(tmp_path):
    pool = _pool_basin(tmp_path)
    certs = tmp_path / "certs"
    certs.mkdir()
    tls = _certificates(certs)
    cluster = Cluster(tmp_path, tls)
    try:
        assert cluster.address.startswith("tls://")
        cluster.worker()
        cluster.wait_for_workers(1)
        out = tmp_path / "tls"
        assert main(BASIN + ["--scheduler", cluster.address, "--out", str(out)] + tls["client"]) == 0
        _assert_same_basin(out, pool)
    finally:
        cluster.close()
