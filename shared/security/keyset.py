"""A key set: the directory ``stairpilot keys init`` fills (docs/security.md).

::

    DIR/ca.pem, ca.key              the certificate authority (ca.key: keep it offline)
    DIR/router.pem, .key, .json5    the router
    DIR/<id>.pem, .key, .json5      each robot, operator and observer
    DIR/identities.json             who is in the set, their grants, the router endpoint

Private keys are written 0600, everything else 0644; DIR itself is made 0700
when it is new. Nothing is written when any file would be replaced, unless
``force``; then every file is made anew (a new CA: every identity needs its
new files) and the files of identities the old set had and the new one does
not are removed.
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from shared import keys
from shared.errors import UserError
from shared.security import certs, policy
from shared.security.zenoh_files import (
    CA,
    RESERVED_NAMES,
    ROBOT_LOCAL_PORT,
    ROUTER,
    Files,
    Identities,
    client_config,
    json5_text,
    robot_config,
    router_config,
)

MANIFEST = "identities.json"
CONFIG_MODE = 0o644
DIRECTORY_MODE = 0o700


@dataclass(frozen=True)
class Grant:
    """One ``--operator`` / ``--observer`` value: ``NAME`` (every robot) or ``NAME=ROBOT,ROBOT``."""

    name: str
    robots: tuple[str, ...] | None  # None: every robot of the set


def parse_grant(text: str, option: str) -> Grant:
    name, sep, robots = text.partition("=")
    try:
        keys.check_name(name, f"{option} name")
    except keys.BadName as exc:
        raise UserError(str(exc)) from None
    if not sep:
        return Grant(name, None)
    ids = tuple(r.strip() for r in robots.split(","))
    for r in ids:
        try:
            keys.check_robot_id(r)
        except keys.BadRobotId as exc:
            raise UserError(f"{option} {text!r}: {exc}") from None
    return Grant(name, ids)


def identities_from(robots: Iterable[str], operators: Iterable[Grant], observers: Iterable[Grant]) -> Identities:
    """The identities, checked: valid names, each unique across roles (ignoring case: they
    are file names), not reserved, every granted robot in the set. UserError otherwise."""
    robots = list(robots)
    operators, observers = list(operators), list(observers)
    if not robots:
        raise UserError("give at least one --robot ID")
    if not operators and not observers:
        raise UserError("give at least one --operator NAME or --observer NAME")
    seen: dict[str, str] = {}
    for role, name in ([("--robot", r) for r in robots] + [("--operator", g.name) for g in operators]
                       + [("--observer", g.name) for g in observers]):
        if role == "--robot":
            try:
                keys.check_robot_id(name)
            except keys.BadRobotId as exc:
                raise UserError(f"--robot: {exc}") from None
        if name.lower() in RESERVED_NAMES:
            raise UserError(f"{role} {name!r} is not allowed; {', '.join(RESERVED_NAMES)} are reserved")
        if name.lower() in seen:
            raise UserError(f"{role} {name!r}: the name is already used by {seen[name.lower()]}; "
                            "every identity needs its own name")
        seen[name.lower()] = f"{role} {name!r}"

    def grants(gs: list[Grant], option: str) -> dict[str, tuple[str, ...]]:
        out = {}
        for g in gs:
            granted = tuple(robots) if g.robots is None else g.robots
            unknown = [r for r in granted if r not in robots]
            if unknown:
                raise UserError(f"{option} {g.name!r} is granted robot {unknown[0]!r}, which is not "
                                "one of the --robot ids")
            out[g.name] = tuple(dict.fromkeys(granted))
        return out

    return Identities(tuple(robots), grants(operators, "--operator"), grants(observers, "--observer"))


def check_router_endpoint(endpoint: str) -> tuple[str, str]:
    """(endpoint, host) of a ``tls/HOST:PORT`` every identity can connect to; UserError otherwise."""
    protocol, host = policy.split_endpoint(endpoint)
    port = endpoint.rsplit(":", 1)[-1] if ":" in endpoint else ""
    rule = "use tls/HOST:PORT with the router's address (e.g. tls/192.168.1.10:7447)"
    if protocol != "tls" or not host or "#" in endpoint or "?" in endpoint:
        raise UserError(f"--router-endpoint {endpoint!r} is not allowed; {rule}")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UserError(f"--router-endpoint {endpoint!r} has no valid port; {rule}")
    if host in ("0.0.0.0", "::"):
        raise UserError(f"--router-endpoint {endpoint!r} is not an address to connect to; {rule}")
    return endpoint, host


@dataclass(frozen=True)
class Layout:
    """The files of a key set in ``directory``; configs name them under ``install_dir``."""

    directory: Path
    install_dir: Path

    def path(self, name: str, suffix: str) -> Path:
        return self.directory / f"{name}{suffix}"

    def files(self, name: str) -> Files:
        return Files(self.install_dir / f"{CA}.pem", self.install_dir / f"{name}.pem",
                     self.install_dir / f"{name}.key")

    def of_identity(self, name: str) -> list[Path]:
        return [self.path(name, s) for s in (".pem", ".key", ".json5")]

    def all_files(self, identities: Identities) -> list[Path]:
        out = [self.path(CA, ".pem"), self.path(CA, ".key"), *self.of_identity(ROUTER)]
        for _role, name in identities.names():
            out += self.of_identity(name)
        return out + [self.directory / MANIFEST]


def _old_names(directory: Path) -> list[str]:
    try:
        old = json.loads((directory / MANIFEST).read_text())
        return [*old.get("robots", []), *old.get("operators", {}), *old.get("observers", {})]
    except (OSError, ValueError, AttributeError):
        return []


def write_key_set(directory: str | Path, identities: Identities, *,
                  router_endpoint: str, install_dir: str | Path | None = None,
                  robot_local_port: int = ROBOT_LOCAL_PORT, valid_days: int = certs.DEFAULT_VALID_DAYS,
                  force: bool = False, now: dt.datetime | None = None) -> list[Path]:
    """Make the CA, every identity's key, certificate and zenoh config in ``directory``.

    Returns the files written. ``install_dir`` (absolute): where the files will
    be on the machines that use them (default: ``directory``, made absolute).
    """
    directory = Path(directory)
    _endpoint, host = check_router_endpoint(router_endpoint)
    if install_dir is not None and not Path(install_dir).is_absolute():
        raise UserError(f"--install-dir {str(install_dir)!r} is not allowed; give an absolute path "
                        "(zenoh resolves certificate paths against its working directory)")
    layout = Layout(directory, Path(install_dir) if install_dir else directory.resolve())
    targets = layout.all_files(identities)
    if directory.exists() and not directory.is_dir():
        raise UserError(f"{str(directory)!r} is not a directory")
    existing = [p for p in targets if p.exists() or p.is_symlink()]
    if existing and not force:
        raise UserError(f"{str(existing[0])!r} already exists ({len(existing)} of the files would be "
                        "replaced); pass --force to make a new CA and every file anew")
    stale = [p for n in _old_names(directory) if n not in {m for _r, m in identities.names()}
             for p in layout.of_identity(n)] if force else []

    ca = certs.make_ca(valid_days=valid_days, now=now)
    router = certs.make_leaf(ca, ROUTER, server=True, hosts=(host,), valid_days=valid_days, now=now)
    leaves = {name: certs.make_leaf(ca, name, valid_days=valid_days, now=now) for _role, name in identities.names()}

    directory.mkdir(mode=DIRECTORY_MODE, parents=True, exist_ok=True)
    written: list[Path] = []

    def put(path: Path, data: bytes, mode: int) -> None:
        certs.write_file(path, data, mode=mode, overwrite=force)
        written.append(path)

    put(layout.path(CA, ".key"), certs.private_key_pem(ca.key), certs.PRIVATE_KEY_MODE)
    put(layout.path(CA, ".pem"), certs.certificate_pem(ca.certificate), certs.CERTIFICATE_MODE)
    configs = {ROUTER: (router, router_config(layout.files(ROUTER), router_endpoint, identities),
                        f"the zenoh router: stairpilot router --zenoh-config {ROUTER}.json5")}
    for role, name in identities.names():
        files = layout.files(name)
        config = (robot_config(files, router_endpoint, robot_local_port) if role == "robot"
                  else client_config(files, router_endpoint))
        configs[name] = (leaves[name], config, f"{role} {name}: --zenoh-config {name}.json5")
    for name, (credential, config, what) in configs.items():
        put(layout.path(name, ".key"), certs.private_key_pem(credential.key), certs.PRIVATE_KEY_MODE)
        put(layout.path(name, ".pem"), certs.certificate_pem(credential.certificate), certs.CERTIFICATE_MODE)
        put(layout.path(name, ".json5"), json5_text(config, what).encode(), CONFIG_MODE)
    manifest = {**identities.to_json(), "router_endpoint": router_endpoint,
                "robot_local_port": robot_local_port, "install_dir": str(layout.install_dir),
                "valid_until": router.certificate.not_valid_after_utc.isoformat()}
    put(directory / MANIFEST, (json.dumps(manifest, indent=2) + "\n").encode(), CONFIG_MODE)
    for path in stale:
        path.unlink(missing_ok=True)
    return written
