"""Which webhook URLs the service sends to: http(s) URLs whose host resolves only to public addresses.

A webhook makes the service send requests where a client says, so it must not become a way into the service's
own network: a target that resolves to a loopback, link-local, private, unspecified, multicast, reserved or
otherwise non-global address is refused, unless LVP_WEBHOOK_ALLOW_PRIVATE=true. The gateway checks at submission
and the delivery worker again before every attempt (a name may resolve elsewhere by then); the worker connects to
the very address it checked, so a second lookup cannot swap it.
"""

import ipaddress
import socket
from dataclasses import dataclass
from urllib.parse import SplitResult, urlsplit

from shared.errors import InvalidInput

MAX_URL_CHARS = 2048
IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address


class UnsafeWebhookTarget(InvalidInput):
    """A webhook URL the service will not send to; `detail` says why."""


@dataclass(frozen=True)
class Target:
    """A checked webhook URL and the address it is to be sent to."""

    url: SplitResult
    address: str

    @property
    def port(self) -> int:
        return self.url.port or (443 if self.url.scheme == "https" else 80)

    @property
    def path(self) -> str:
        return (self.url.path or "/") + (f"?{self.url.query}" if self.url.query else "")


def check_syntax(url: str) -> SplitResult:
    """The parts of an absolute http(s) URL with a host and no credentials; ValueError otherwise."""
    if len(url) > MAX_URL_CHARS:
        raise ValueError(f"must be at most {MAX_URL_CHARS} characters")
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise ValueError(f"must be an http or https URL, got scheme {parts.scheme or 'none'!r}")
    if not parts.hostname:
        raise ValueError("must name a host")
    if parts.username is not None or parts.password is not None:
        raise ValueError("must not carry credentials (user:password@)")
    try:
        parts.port  # noqa: B018  # raises for a port that is not a number in 0..65535
    except ValueError as exc:
        raise ValueError(f"has an invalid port ({exc})") from None
    if any(c.isspace() for c in url):
        raise ValueError("must not contain whitespace")
    return parts


def why_refused(address: IPAddress) -> str | None:
    """The kind of address that makes a target refused, None for a public one."""
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    for kind in ("loopback", "link_local", "private", "unspecified", "multicast", "reserved"):
        if getattr(address, f"is_{kind}"):
            return kind.replace("_", "-")
    return None if address.is_global else "not globally routable"


def resolve(url: str, allow_private: bool) -> Target:
    """Check `url` and resolve its host; UnsafeWebhookTarget when it is malformed, does not resolve, or resolves to
    any refused address (unless `allow_private`)."""
    try:
        parts = check_syntax(url)
    except ValueError as exc:
        raise UnsafeWebhookTarget(f"webhook {exc}") from None
    host = parts.hostname
    assert host is not None
    try:
        infos = socket.getaddrinfo(host, parts.port or 0, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as exc:
        raise UnsafeWebhookTarget(f"webhook host {host!r} does not resolve ({exc})") from None
    addresses = [ipaddress.ip_address(str(info[4][0]).split("%")[0]) for info in infos]
    if not allow_private:
        for address in addresses:
            if reason := why_refused(address):
                raise UnsafeWebhookTarget(
                    f"webhook host {host!r} resolves to {address}, a {reason} address; targets in loopback, "
                    "link-local and private ranges are refused (LVP_WEBHOOK_ALLOW_PRIVATE=true allows them)"
                )
    return Target(url=parts, address=str(addresses[0]))
