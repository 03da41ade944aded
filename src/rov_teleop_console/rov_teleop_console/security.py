# SPDX-License-Identifier: Apache-2.0
"""The console's access rules (ROS-free): token, Origin and Host, static paths, rates.

- Bound to loopback, the console needs no token unless one is given; bound to any other
  address it always needs one (given, or generated at start and printed in the URL).
- The token arrives once in the URL (`/?token=...`); the server answers with an
  HttpOnly, SameSite=Strict cookie and a redirect that drops it from the address bar.
  From then on the cookie carries it: the page's script never sees it, and no other
  site's page can make the browser send it.
- State-changing requests are POSTs with the token (cookie, or an `Authorization:
  Bearer` header for scripts) and, when a browser sends them, a same-origin Origin.
- WebSocket upgrades must carry a same-origin Origin (browsers always send one; a
  missing Origin is refused too). On loopback the Host must be a loopback name: a page
  of another site whose name was re-pointed at 127.0.0.1 (DNS rebinding) is refused.
- Static files come from one folder; names with `..`, backslashes, NUL, hidden parts or
  symlinks leading out of the folder are refused.
- Requests are limited per client address by token buckets.
"""
from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
import hmac
import ipaddress
from pathlib import Path
import secrets
import time
from urllib.parse import urlsplit

COOKIE_NAME = 'rov_console_token'
LOOPBACK_NAMES = ('localhost', '127.0.0.1', '::1', '[::1]')
MIN_TOKEN_LENGTH = 16


def is_loopback(address: str) -> bool:
    """Return True for a loopback address or name (127.0.0.0/8, ::1, localhost)."""
    if address.strip('[]') == 'localhost':
        return True
    try:
        return ipaddress.ip_address(address.strip('[]')).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """Return a fresh random access token (URL-safe, 32 bytes of entropy)."""
    return secrets.token_urlsafe(32)


def token_problem(token: str) -> str | None:
    """Return what is wrong with a token a user chose, or None."""
    if len(token) < MIN_TOKEN_LENGTH:
        return f'must be at least {MIN_TOKEN_LENGTH} characters'
    if not all(c.isalnum() or c in '-_.~' for c in token):
        return 'may hold only letters, digits and - _ . ~ (it travels in a URL)'
    return None


@dataclass(frozen=True)
class AccessPolicy:
    """Who may use the console: the token (None: none needed) and the loopback rule."""

    bind: str
    port: int
    token: str | None

    @classmethod
    def create(cls, bind: str, port: int, token: str = '') -> AccessPolicy:
        """Build the policy; off loopback without a token, one is generated."""
        if token:
            problem = token_problem(token)
            if problem:
                raise ValueError(f'token {problem}')
        elif not is_loopback(bind):
            token = new_token()
        return cls(bind=bind, port=port, token=token or None)

    @property
    def loopback(self) -> bool:
        return is_loopback(self.bind)

    def url(self, port: int | None = None) -> str:
        """Return the URL the pilot opens (with the token, where one is needed)."""
        host = self.bind
        if host in ('0.0.0.0', '::'):
            host = '127.0.0.1'
        if ':' in host and not host.startswith('['):
            host = f'[{host}]'
        base = f'http://{host}:{port or self.port}/'
        return base + (f'?token={self.token}' if self.token else '')

    def token_ok(self, presented: str | None) -> bool:
        """Return True where no token is needed or the presented one is right."""
        if self.token is None:
            return True
        if not presented:
            return False
        return hmac.compare_digest(presented.encode(), self.token.encode())

    def host_ok(self, host: str | None) -> bool:
        """Return True for a Host header this console may answer (DNS rebinding guard)."""
        if not host:
            return False
        if not self.loopback:
            return True  # off loopback the token guards; the name is the user's choice
        name = urlsplit(f'//{host}').hostname or ''
        return is_loopback(name)

    def origin_ok(self, origin: str | None, host: str | None) -> bool:
        """Return True where Origin is this console's own: http://<Host>."""
        if not origin or not host or not self.host_ok(host):
            return False
        parts = urlsplit(origin)
        return parts.scheme == 'http' and parts.netloc.lower() == host.lower()


def bearer(header: str | None) -> str | None:
    """Return the token of an `Authorization: Bearer <token>` header, or None."""
    if header and header.lower().startswith('bearer '):
        return header[7:].strip() or None
    return None


def resolve_static(root: Path, name: str) -> Path | None:
    """Return the file `name` inside root, or None for anything that leaves it.

    name is the request path below the static prefix, already percent-decoded.
    """
    if not name or '\x00' in name or '\\' in name or name.startswith('/'):
        return None
    parts = name.split('/')
    if any(part in ('', '.', '..') or part.startswith('.') for part in parts):
        return None
    base = root.resolve()
    try:
        path = (base / name).resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    if base not in path.parents or not path.is_file():
        return None
    return path


class RateLimiter:
    """Token buckets per key (a client address): `rate` per second, bursts of `burst`.

    At most max_keys buckets are kept (least recently used go first), so a flood of
    addresses cannot grow memory without bound.
    """

    def __init__(self, rate: float, burst: float, max_keys: int = 1024,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if rate <= 0 or burst < 1:
            raise ValueError('rate must be > 0 and burst >= 1')
        self.rate = rate
        self.burst = burst
        self._clock = clock
        self._max_keys = max_keys
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()

    def allow(self, key: str) -> bool:
        now = self._clock()
        level, last = self._buckets.pop(key, (self.burst, now))
        level = min(self.burst, level + (now - last) * self.rate)
        allowed = level >= 1.0
        if allowed:
            level -= 1.0
        self._buckets[key] = (level, now)
        while len(self._buckets) > self._max_keys:
            self._buckets.popitem(last=False)
        return allowed
