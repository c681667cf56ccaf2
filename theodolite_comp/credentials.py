"""Credentials kept out of every output: URLs and the texts that hold them, masked.

One rule (`mask_url`) for every place a database URL, or a text that may hold
one (a parameter file, a bag's metadata, a log line), is written or shown:
the password of the user information and the value of any query parameter
named like a credential become ``***``. `mask_credentials` applies it to
every URL found in a text; a masked password is recognised
(`has_masked_password`) so that a masked URL used again is refused clearly.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol
from urllib.parse import unquote

#: What stands for a credential.
MASK = "***"

#: Query parameters whose value is a credential (libpq: password, sslpassword; and the like).
_SECRET_QUERY_KEY = re.compile(r"pass|pwd|secret|token|key", re.IGNORECASE)


@dataclass(frozen=True)
class _UrlParts:
    """A URL cut where credentials can hide, without trusting it to be well formed.

    ``scheme`` ends with ``://`` (empty when there is none); ``userinfo`` is
    everything before the last ``@`` of the part before ``?`` (None without an
    ``@``, or without an authority: ``sqlite:///path``), so that an unencoded
    ``@`` or ``/`` in a password stays inside it.
    """

    scheme: str
    userinfo: str | None
    rest: str
    query: str | None

    @classmethod
    def of(cls, url: str) -> _UrlParts:
        scheme, sep, tail = url.partition("://")
        if not sep:
            scheme, tail = "", url
        else:
            scheme += sep
        base, qmark, query = tail.partition("?")
        userinfo = None
        at = base.rfind("@")
        if at >= 0 and not base.startswith("/"):
            userinfo, base = base[:at], base[at:]
        return cls(scheme, userinfo, base, query if qmark else None)

    @property
    def password(self) -> str | None:
        if self.userinfo is None or ":" not in self.userinfo:
            return None
        return self.userinfo.partition(":")[2]

    def query_secrets(self) -> list[str]:
        pairs = (item.partition("=") for item in (self.query or "").split("&"))
        return [value for key, _, value in pairs if value and _SECRET_QUERY_KEY.search(key)]

    def masked(self) -> str:
        text = self.scheme
        if self.userinfo is not None:
            user, colon, _ = self.userinfo.partition(":")
            text += f"{user}:{MASK}" if colon else user
        text += self.rest
        if self.query is not None:
            items = []
            for item in self.query.split("&"):
                key, eq, value = item.partition("=")
                secret = eq and value and _SECRET_QUERY_KEY.search(key)
                items.append(f"{key}={MASK}" if secret else item)
            text += "?" + "&".join(items)
        return text


class RenderableUrl(Protocol):
    """A URL object that renders itself (SQLAlchemy's ``URL``)."""

    def render_as_string(self, hide_password: bool = True) -> str: ...


def mask_url(url: str | RenderableUrl) -> str:
    """The URL with every credential replaced by ``***``, also for malformed URLs.

    The password of the user information (even one holding an unencoded
    ``@`` or ``/``) and the value of any query parameter named like a
    credential (``?password=...``, ``sslpassword``, ``token`` ...) are masked.
    """
    text = url if isinstance(url, str) else url.render_as_string(hide_password=False)
    return _UrlParts.of(text).masked()


def url_secrets(url: str) -> list[str]:
    """Every credential in a URL, as written and percent-decoded, longest first.

    For scrubbing the drivers' messages, which may quote them.
    """
    parts = _UrlParts.of(str(url))
    found = [*parts.query_secrets(), *([parts.password] if parts.password else [])]
    secrets = {s for value in found for s in (value, unquote(value)) if s}
    return sorted(secrets, key=len, reverse=True)


#: A URL in running text: a scheme, then everything up to white space, a quote or a bracket.
_URL_IN_TEXT = re.compile(r"""[A-Za-z][A-Za-z0-9+.\-]*://[^\s'"<>`]+""")


def mask_credentials(text: str, urls: Iterable[str] = ()) -> str:
    """``text`` with the credentials of every URL in it masked (`mask_url`).

    ``urls`` are URLs known to be in the text (a parameter file's
    ``database_url`` as loaded): they are masked wherever they occur first,
    whole, so that a password holding a quote or a space is masked too.
    """
    for url in sorted({u for u in urls if u}, key=len, reverse=True):
        masked = mask_url(url)
        if masked != url:
            text = text.replace(url, masked)
    return _URL_IN_TEXT.sub(lambda m: mask_url(m.group(0)), text)


def has_masked_password(url: str) -> bool:
    """Whether the URL's password is the mask (a URL copied from an output of this package)."""
    return _UrlParts.of(url).password == MASK
