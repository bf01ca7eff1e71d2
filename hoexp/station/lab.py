"""A station spread over a lab network: roles, certificates, zenoh configs with access control.

On loopback (the default) every hoexp process trusts the machine it runs on. Across machines,
each process proves its role with a TLS client certificate signed by the lab's own CA (mutual
TLS: zenoh refuses a connection without one), and the station's router lets each role put only
what that role publishes:

==========  ==========================================  =============================================
role        processes                                   may put (``hoexp/<station>/...``)
==========  ==========================================  =============================================
loop        ``hoexp run``, ``hoexp session``,           ``motion/setpoint``, ``loop/status``,
            ``hoexp console`` (the session runner)      ``recording/closed``, ``display/screen``,
                                                        ``display/values``
platform    ``hoexp platform`` or a lab's own bridge    ``platform/state``, ``platform/rejected``,
                                                        the liveliness token ``platform/alive``
analysis    ``hoexp analysis-service``                  ``analysis/summary``, ``analysis/error``,
                                                        the liveliness token ``analysis/alive``
display     ``hoexp display``                           ``display/frame``, the liveliness token
                                                        ``display/alive``
viewer      dashboards, replay, a colleague's laptop    nothing (reads every station key)
==========  ==========================================  =============================================

Everything else is denied, including every key outside ``hoexp/<station>/``. The router is
``hoexp router`` (or ``zenohd`` with the same config); it is the only process that listens,
and every other process is a client of it. :func:`make_lab` writes the CA, one certificate
per role and one zenoh config per role with ``openssl`` (docs/security.md).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from hoexp.errors import FaultError, HoexpError, UsageError
from hoexp.interfaces import role_keys

__all__ = ["ROLES", "Role", "access_control", "client_config", "make_lab", "router_config"]


@dataclass(frozen=True)
class Role:
    processes: str
    puts: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()


_PROCESSES = {
    "loop": "hoexp run / session / console",
    "platform": "hoexp platform or a lab's platform bridge",
    "analysis": "hoexp analysis-service",
    "display": "hoexp display (the participant's screen)",
    "viewer": "read-only clients",
}
ROLES: dict[str, Role] = {
    name: Role(processes, role_keys(name, "put"), role_keys(name, "token")) for name, processes in _PROCESSES.items()
}
"""Who may publish what (from the publishers in :data:`hoexp.interfaces.INTERFACES`): the table
the router's access control is made from."""

_READ = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"]
_DELIVER = [
    "put",
    "delete",
    "declare_subscriber",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "query",
    "reply",
]


def access_control(station: str) -> dict:
    """The router's ``access_control`` section: deny by default, each role's puts by certificate name."""
    from hoexp.plan.names import check_name  # here: the CLI builds its help from ROLES without pydantic

    check_name("station name", station)
    base = f"hoexp/{station}"
    rules = [
        {"id": "read", "permission": "allow", "flows": ["ingress"], "messages": _READ, "key_exprs": [f"{base}/**"]},
        {
            "id": "deliver",
            "permission": "allow",
            "flows": ["egress"],
            "messages": _DELIVER,
            "key_exprs": [f"{base}/**"],
        },
    ]
    subjects = [{"id": "lab", "cert_common_names": sorted(ROLES)}]
    policies = [{"rules": ["read", "deliver"], "subjects": ["lab"]}]
    for name, role in ROLES.items():
        ids = []
        if role.puts:
            ids.append(f"{name}-put")
            rules.append(
                {
                    "id": f"{name}-put",
                    "permission": "allow",
                    "flows": ["ingress"],
                    "messages": ["put", "delete"],
                    "key_exprs": [f"{base}/{k}" for k in role.puts],
                }
            )
        if role.tokens:
            ids.append(f"{name}-token")
            rules.append(
                {
                    "id": f"{name}-token",
                    "permission": "allow",
                    "flows": ["ingress"],
                    "messages": ["liveliness_token"],
                    "key_exprs": [f"{base}/{k}" for k in role.tokens],
                }
            )
        if ids:
            subjects.append({"id": name, "cert_common_names": [name]})
            policies.append({"rules": ids, "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


_NO_SCOUTING = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def router_config(listen: str, station: str, folder: str = ".") -> dict:
    """Zenoh config of the station's router: TLS with client certificates required, role ACL."""
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": _NO_SCOUTING,
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": f"{folder}/ca.pem",
                    "listen_private_key": f"{folder}/router.key",
                    "listen_certificate": f"{folder}/router.pem",
                    "enable_mtls": True,
                    "close_link_on_expiration": True,
                }
            }
        },
        "access_control": access_control(station),
    }


def client_config(role: str, connect: str, folder: str = ".") -> dict:
    """Zenoh config of one role's processes: a client of the router, with the role's certificate."""
    if role not in ROLES:
        raise HoexpError(f"unknown role {role!r} (allowed: {', '.join(ROLES)})")
    return {
        "mode": "client",
        "connect": {"endpoints": [connect]},
        "scouting": _NO_SCOUTING,
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": f"{folder}/ca.pem",
                    "connect_private_key": f"{folder}/{role}.key",
                    "connect_certificate": f"{folder}/{role}.pem",
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                }
            }
        },
    }


def _openssl(openssl: str, *args: str, cwd: Path) -> None:
    proc = subprocess.run([openssl, *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        raise FaultError(f"openssl {args[0]} failed (exit {proc.returncode}): {lines[-1] if lines else 'no message'}")


def _sign(openssl: str, out: Path, name: str, extensions: str, days: int) -> None:
    (out / f"{name}.ext").write_text(extensions)
    _openssl(openssl, "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
             "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=out)  # fmt: skip
    _openssl(openssl, "x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", f"{name}.pem", "-days", str(days), "-extfile", f"{name}.ext", cwd=out)  # fmt: skip
    (out / f"{name}.csr").unlink()
    (out / f"{name}.ext").unlink()
    (out / f"{name}.key").chmod(0o600)


def _json5(comment: str, data: dict) -> str:
    return "".join(f"// {line}\n" for line in comment.splitlines()) + json.dumps(data, indent=2) + "\n"


def make_lab(
    out: str | Path,
    router_host: str,
    *,
    port: int = 7447,
    station: str = "lab",
    days: int = 825,
    openssl: str = "openssl",
) -> list[Path]:
    """Write a lab's CA, a certificate per role and the zenoh configs into `out` (must not exist).

    Parameters
    ----------
    out : path
        New folder. ``ca.key`` stays with whoever administers the lab; each machine gets
        ``ca.pem``, its role's ``<role>.key``/``<role>.pem`` and ``<role>.json5`` (the router:
        ``router.*``), in one folder, at any path (hoexp resolves the paths in a config against
        the config file's folder).
    router_host : str
        IP address or DNS name the clients use to reach the router (written into its certificate).
    port : int
        The router's TCP port.
    station : str
        Station name of the keys the ACL allows.
    days : int
        Validity of the role and router certificates (the CA: 10 years).
    """
    from hoexp.plan.names import check_name  # here: the CLI builds its help from ROLES without pydantic

    check_name("station name", station)
    if not router_host or any(c in router_host for c in "/, \n"):
        raise UsageError(f"--router {router_host!r}: give the router's IP address or host name")
    if shutil.which(openssl) is None:
        raise HoexpError(f"{openssl!r} not found: install OpenSSL (Debian: apt install openssl)")
    out = Path(out)
    if out.exists():
        raise HoexpError(f"{out} exists; a lab's keys are never overwritten (choose a new folder)")
    out.parent.mkdir(parents=True, exist_ok=True)
    final, out = out, Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        _make_lab(out, router_host, port, station, days, openssl)
        out.rename(final)  # all or nothing: a failed run leaves no half-made folder (and no stray ca.key)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return sorted(final.iterdir())


def _make_lab(out: Path, router_host: str, port: int, station: str, days: int, openssl: str) -> None:
    out.chmod(0o700)
    _openssl(openssl, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
             "-keyout", "ca.key", "-out", "ca.pem", "-days", "3650", "-subj", f"/CN=hoexp lab CA {station}",
             "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign",
             cwd=out)  # fmt: skip
    (out / "ca.key").chmod(0o600)
    host = router_host.strip("[]")
    san = f"IP:{host}" if host.replace(".", "").isdigit() or ":" in host else f"DNS:{host}"
    leaf = "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\n"
    _sign(openssl, out, "router", leaf + f"extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName={san}\n", days)
    for role in ROLES:
        _sign(openssl, out, role, leaf + "extendedKeyUsage=clientAuth\n", days)
    (out / "ca.srl").unlink(missing_ok=True)
    address = f"[{host}]" if ":" in host else host
    (out / "router.json5").write_text(
        _json5(
            f"hoexp station {station!r}: the router (`hoexp router --zenoh-config router.json5`).\n"
            "Needs ca.pem, router.key, router.pem beside it. Made by `hoexp lab-config`.",
            router_config(f"tls/[::]:{port}" if ":" in host else f"tls/0.0.0.0:{port}", station),
        )
    )
    for role, spec in ROLES.items():
        (out / f"{role}.json5").write_text(
            _json5(
                f"hoexp station {station!r}, role {role} ({spec.processes}): `--zenoh-config {role}.json5`.\n"
                f"Needs ca.pem, {role}.key, {role}.pem beside it. Made by `hoexp lab-config`.",
                client_config(role, f"tls/{address}:{port}"),
            )
        )
