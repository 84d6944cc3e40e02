"""API keys (kept only as SHA-256 digests, compared in constant time, scoped) and the security
headers of every response.

A key is configured in plain (``FROD_API_KEYS``) or already hashed (``FROD_API_KEY_HASHES``) as
``KEY[:SCOPE[:ACCOUNT]]``. The scope ``rw`` (the default) may do anything, ``ro`` may only read
(``GET``/``HEAD``). Jobs belong to the key that submitted them, or to its account when it names
one: keys of one account (a ``rw`` key for a pipeline, a ``ro`` key for a dashboard) share their
jobs. :func:`hashed_settings` turns the plain keys into digests when the app is built, so the
running service never holds a key it could leak, and a caller is identified by comparing the
digest of the key it offers with every configured digest.
"""

from __future__ import annotations

import hashlib
import hmac
import re
from dataclasses import dataclass
from typing import Iterable, Literal

from .settings import Settings

__all__ = [
    "SAFE_METHODS",
    "SECURITY_HEADERS",
    "ApiKey",
    "Scope",
    "hash_key",
    "hashed_settings",
    "identify_key",
    "key_table",
    "parse_hashed_key",
    "principal_of",
    "split_entry",
]

Scope = Literal["rw", "ro"]
#: Methods a read-only key may use: they change nothing (RFC 9110, section 9.2.1).
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_SCOPES = ("rw", "ro")
_DIGEST_HEX = re.compile(r"^[0-9a-fA-F]{64}$")
_ACCOUNT = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")

#: Headers added to every response that does not set them itself. The content type is never
#: to be guessed, nothing is sent as a referrer, and responses that are not HTML pages (JSON,
#: problems, meshes) may neither load anything nor be framed. HTML pages set their own policy.
SECURITY_HEADERS: tuple[tuple[str, str], ...] = (
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
)
#: Content-Security-Policy of every response that is not an HTML page and sets none itself.
NON_HTML_CSP = "default-src 'none'; frame-ancestors 'none'"


@dataclass(frozen=True)
class ApiKey:
    """One configured API key: the SHA-256 digest of its text, its scope and its account."""

    digest: bytes
    scope: Scope = "rw"
    account: str | None = None

    @property
    def read_only(self) -> bool:
        """Whether the key may only read."""
        return self.scope == "ro"

    @property
    def principal(self) -> str:
        """Owner name of the jobs this key submits (see :func:`principal_of`)."""
        return principal_of(self.digest, self.account)

    def entry(self) -> str:
        """The key as a ``FROD_API_KEY_HASHES`` entry (``<hex digest>:<scope>[:<account>]``)."""
        return f"{self.digest.hex()}:{self.scope}" + (f":{self.account}" if self.account else "")


def hash_key(key: str) -> bytes:
    """SHA-256 digest of a key's text (UTF-8)."""
    return hashlib.sha256(key.encode("utf-8")).digest()


def principal_of(digest: bytes, account: str | None = None) -> str:
    """The principal (owner name of jobs) of a key: its account, or else its digest.

    Only half the digest is kept: enough to tell keys apart, not enough to check a guess.
    """
    if account:
        return "account:" + account
    return "key:" + digest.hex()[:32]


def split_entry(entry: str) -> tuple[str, Scope, str | None]:
    """``KEY[:SCOPE[:ACCOUNT]]`` -> ``(KEY, SCOPE, ACCOUNT)``; the scope defaults to ``rw``.

    Fields are taken from the right, and only when they are what they must be (``ro``/``rw``,
    then an account name of letters, digits, ``_.-``), so a key may hold colons: a key that
    itself ends in ``:ro`` or ``:rw`` only has to be given with an explicit scope.
    """
    text, colon, last = entry.rpartition(":")
    if colon and text and last in _SCOPES:
        return text, last, None  # type: ignore[return-value]
    if colon and text and _ACCOUNT.match(last):
        key, colon, scope = text.rpartition(":")
        if colon and key and scope in _SCOPES:
            return key, scope, last  # type: ignore[return-value]
    return entry, "rw", None


def parse_hashed_key(entry: str) -> ApiKey:
    """An ``FROD_API_KEY_HASHES`` entry, ``<64 hex digits>[:SCOPE[:ACCOUNT]]``, as an
    :class:`ApiKey`.

    Raises
    ------
    ValueError
        The entry is not 64 hexadecimal digits with an optional scope and account.
    """
    text, scope, account = split_entry(entry.strip())
    if not _DIGEST_HEX.match(text):
        raise ValueError("an API key hash must be 64 hexadecimal digits (a SHA-256), "
                         "optionally followed by ':ro' or ':rw' and ':<account>'")
    return ApiKey(bytes.fromhex(text), scope, account)


def key_table(settings: Settings) -> tuple[ApiKey, ...]:
    """Every key the settings accept, plain ones hashed on the way."""
    keys = []
    for secret in settings.api_keys:
        text, scope, account = split_entry(secret.get_secret_value())
        keys.append(ApiKey(hash_key(text), scope, account))
    keys.extend(parse_hashed_key(entry) for entry in settings.api_key_hashes)
    return tuple(keys)


def hashed_settings(settings: Settings) -> Settings:
    """A copy of ``settings`` whose plain API keys are replaced by their digests.

    The service keeps this copy, so no plain key stays referenced by it.
    """
    if not settings.api_keys:
        return settings
    entries = [key.entry() for key in key_table(settings)]
    return settings.model_copy(update={"api_keys": [], "api_key_hashes": entries})


def identify_key(offered: str, keys: Iterable[ApiKey]) -> ApiKey | None:
    """The configured key whose digest is the digest of ``offered``, or None.

    Digests of equal length are compared with :func:`hmac.compare_digest`, against every key
    whatever matched before, so neither the time taken nor the order of the keys tells an
    attacker how close a guess came or which key it nearly was.
    """
    digest = hash_key(offered)
    found: ApiKey | None = None
    for key in keys:
        if hmac.compare_digest(digest, key.digest) and found is None:
            found = key
    return found
