"""Secure unless told otherwise: may this zenoh config go beyond the loopback?

:func:`check_endpoints` is pure (no sockets, no files): it reads the config's
mode, endpoints, TLS and access control and says what is missing. A config
whose every endpoint is on loopback (127.0.0.0/8, ::1, ``localhost``, a unix
socket) needs nothing. One that listens on or connects to anything else needs

* every such endpoint to be ``tls/`` (a ``tcp/``, ``udp/``, ``quic/``, ``ws/``
  … endpoint off loopback is refused),
* ``transport/link/tls``: ``root_ca_certificate`` (else any public CA would
  do), ``enable_mtls: true``, and the certificate and key of its side
  (``listen_*`` to listen, ``connect_*`` to connect),
* for a router, or a peer that listens off loopback (it is what others connect
  to): ``access_control`` enabled with ``default_permission: "deny"``.

Multicast scouting is refused whatever the endpoints (it reaches the whole
LAN, and peers found that way talk past the router). Zenoh's defaults count:
a peer or router whose config names no listen endpoint listens on every
interface (``tcp/[::]:0``, ``tcp/[::]:7447``), and multicast scouting is on
unless switched off.
"""

from __future__ import annotations

import ipaddress
import json
from collections.abc import Callable, Mapping
from typing import Any

import zenoh

from shared.errors import UserError

DEFAULT_LISTEN = {"router": ["tcp/[::]:7447"], "peer": ["tcp/[::]:0"], "client": []}
LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")  # never leave the machine
TLS = "tls"


class InsecureConfig(UserError):
    """The config would expose the session off loopback without TLS, mTLS or access control."""


Getter = Callable[[str], Any]


def _getter(config: zenoh.Config | Mapping[str, Any]) -> Getter:
    """``get(path)`` -> the value at ``a/b/c`` (None when unset), for a zenoh.Config or a dict."""
    if isinstance(config, zenoh.Config):
        def get(path: str) -> Any:
            try:
                return json.loads(config.get_json(path))
            except (zenoh.ZError, ValueError):
                return None
        return get

    def get_from_dict(path: str) -> Any:
        node: Any = config
        for part in path.split("/"):
            if not isinstance(node, Mapping) or part not in node:
                return None
            node = node[part]
        return node
    return get_from_dict


def _for_mode(value: Any, mode: str, default: list[str]) -> list[Any]:
    """An endpoint list as zenoh reads it: a list, or ``{router: [...], peer: [...], client: [...]}``."""
    if value is None:
        return list(default)
    if isinstance(value, Mapping):
        value = value.get(mode, [])
    return list(value or [])


def _flatten(endpoints: list[Any]) -> list[str]:
    """Endpoint strings; a ``{strategy, locators}`` entry counts each of its locators."""
    out: list[str] = []
    for e in endpoints:
        if isinstance(e, Mapping):
            out.extend(str(x) for x in e.get("locators", []))
        else:
            out.append(str(e))
    return out


def split_endpoint(endpoint: str) -> tuple[str, str]:
    """(protocol, host) of ``proto/host:port[?metadata][#config]``; host '' when there is none."""
    locator = endpoint.split("#", 1)[0].split("?", 1)[0]
    protocol, _, address = locator.partition("/")
    if address.startswith("["):  # [v6]:port
        host = address[1:].split("]", 1)[0]
    else:
        host = address.rsplit(":", 1)[0] if ":" in address else address
    return protocol.lower(), host


def is_loopback(endpoint: str) -> bool:
    """True when ``endpoint`` cannot be reached from another machine."""
    protocol, host = split_endpoint(endpoint)
    if protocol in LOCAL_PROTOCOLS:
        return True
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve anywhere


def problems(config: zenoh.Config | Mapping[str, Any]) -> list[str]:
    """What is missing before ``config`` may go off loopback; empty when nothing is."""
    get = _getter(config)
    mode = get("mode") or "peer"
    listen = [e for e in _flatten(_for_mode(get("listen/endpoints"), mode, DEFAULT_LISTEN.get(mode, [])))
              if not is_loopback(e)]
    connect = [e for e in _flatten(_for_mode(get("connect/endpoints"), mode, []))
               if not is_loopback(e)]
    found: list[str] = []
    if get("scouting/multicast/enabled") is not False:
        found.append("multicast scouting is on (set scouting/multicast/enabled: false)")
    exposed = listen + connect
    if not exposed:
        return found
    plain = [e for e in exposed if split_endpoint(e)[0] != TLS]
    if plain:
        found.append(f"{', '.join(plain)} {'is' if len(plain) == 1 else 'are'} off loopback and not tls/")
    tls = get("transport/link/tls") or {}
    missing = []
    if not tls.get("root_ca_certificate"):
        missing.append("root_ca_certificate")
    if tls.get("enable_mtls") is not True:
        missing.append("enable_mtls: true")
    if listen:
        missing += [k for k in ("listen_certificate", "listen_private_key") if not tls.get(k)]
    if connect:
        missing += [k for k in ("connect_certificate", "connect_private_key") if not tls.get(k)]
    if missing:
        found.append(f"transport/link/tls lacks {', '.join(missing)}")
    if mode == "router" or listen:
        # what others connect to decides what they may do: a router, or a peer listening off
        # loopback (mTLS alone would let any certificate of the CA past the router's rules)
        acl = get("access_control") or {}
        if acl.get("enabled") is not True or acl.get("default_permission", "deny") != "deny":
            found.append('access_control is not enabled with default_permission "deny"')
    return found


def open_loopback(config: zenoh.Config | Mapping[str, Any] | None) -> bool:
    """True when ``config`` (None: this machine's loopback defaults) is an open loopback set-up:
    every endpoint on loopback and no mutual TLS, so any process on this machine can connect
    and send in any name. What the console's status line warns about (the demo)."""
    if config is None:
        return True
    get = _getter(config)
    mode = get("mode") or "peer"
    endpoints = (_flatten(_for_mode(get("listen/endpoints"), mode, DEFAULT_LISTEN.get(mode, [])))
                 + _flatten(_for_mode(get("connect/endpoints"), mode, [])))
    if not all(is_loopback(e) for e in endpoints):
        return False
    tls = get("transport/link/tls") or {}
    mutual = tls.get("enable_mtls") is True and bool(tls.get("root_ca_certificate"))
    return not (mutual and endpoints and all(split_endpoint(e)[0] == TLS for e in endpoints))


def certificate_path(config: zenoh.Config | Mapping[str, Any] | None) -> str | None:
    """The client certificate ``config`` connects with (``transport/link/tls/connect_certificate``)."""
    if config is None:
        return None
    value = _getter(config)("transport/link/tls/connect_certificate")
    return str(value) if value else None


def check_endpoints(config: zenoh.Config | Mapping[str, Any], insecure: bool = False) -> str | None:
    """None when ``config`` is safe to open; otherwise raise InsecureConfig (one line saying
    what is missing), or with ``insecure`` return that line as a warning."""
    found = problems(config)
    if not found:
        return None
    text = "; ".join(found)
    if insecure:
        return f"insecure zenoh config allowed by --insecure: {text}"
    raise InsecureConfig(f"insecure zenoh config: {text} (use the files `stairpilot keys init` writes, "
                         "or pass --insecure)")
