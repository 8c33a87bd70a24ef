"""The maintainers' secret key of hidden evaluations, and what is derived from it.

A hidden (secret-key) run derives every random stream of a scenario from
``HMAC-SHA256(key, "roadbench/scenario/v1:" + public id)`` instead of from the public seed:
the same key and id give the same drive bit for bit, and without the key the drive cannot
be recomputed (the id's seed is not used). The estimator's task is named by an opaque id,
``hidden-`` + 16 hex digits of ``HMAC(key, "roadbench/task/v1:" + id)``, from which neither
the public id nor the key can be recovered. Rows carry the key's *fingerprint* (16 hex
digits of SHA-256 over a domain tag and the key), never the key.

Key file: 32 random bytes as 64 hex characters on one line (what ``roadbench keygen``
writes, mode 0600). A file that is missing, unreadable, empty, malformed, or readable by
group or others is refused with a :class:`SecretKeyError`.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

__all__ = ["SecretKey", "SecretKeyError", "ENV_VAR", "keygen"]

#: Environment variable naming the key file (``roadbench run`` reads it).
ENV_VAR = "ROADBENCH_SECRET_KEY"
_SCENARIO_TAG = b"roadbench/scenario/v1:"
_TASK_TAG = b"roadbench/task/v1:"
_FINGERPRINT_TAG = b"roadbench/fingerprint/v1:"
_STORE_TAG = b"roadbench/store/v1"


class SecretKeyError(ValueError):
    """A key file that cannot be used (the message is one line, naming the file)."""


class SecretKey:
    """A loaded key. Never printed, pickled or compared by value in logs; only
    :attr:`fingerprint` leaves the parent process."""

    __slots__ = ("_key", "fingerprint", "path")

    def __init__(self, key: bytes, path: str | Path | None = None) -> None:
        if len(key) < 16:
            raise SecretKeyError("a secret key needs at least 16 bytes")
        self._key = bytes(key)
        self.path = None if path is None else Path(path)
        #: 16 hex digits identifying the key (safe to publish).
        self.fingerprint = hashlib.sha256(_FINGERPRINT_TAG + self._key).hexdigest()[:16]

    @classmethod
    def load(cls, path: str | Path) -> SecretKey:
        """The key in ``path`` (64 hex characters, one line; mode 0600 or stricter)."""
        p = Path(path)
        try:
            st = p.stat()
        except FileNotFoundError:
            raise SecretKeyError(f"secret key file {p} does not exist") from None
        except OSError as exc:
            raise SecretKeyError(f"secret key file {p}: {exc.strerror}") from None
        if not stat.S_ISREG(st.st_mode):
            raise SecretKeyError(f"secret key file {p} is not a regular file")
        if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SecretKeyError(
                f"secret key file {p} is readable by others (mode {stat.S_IMODE(st.st_mode):o});"
                f" run: chmod 600 {p}"
            )
        try:
            text = p.read_text().strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise SecretKeyError(f"secret key file {p} cannot be read: {exc}") from None
        if not text:
            raise SecretKeyError(f"secret key file {p} is empty")
        try:
            key = bytes.fromhex(text)
        except ValueError:
            key = b""
        if len(key) != 32 or "\n" in text:
            raise SecretKeyError(
                f"secret key file {p} must hold 64 hex characters on one line "
                "(roadbench keygen FILE writes one)"
            )
        return cls(key, p)

    def scenario_entropy(self, public_id: str) -> int:
        """The 256-bit seed of every random stream of ``public_id`` in a hidden run."""
        digest = hmac.new(self._key, _SCENARIO_TAG + public_id.encode(), hashlib.sha256)
        return int.from_bytes(digest.digest(), "big")

    def task_id(self, public_id: str, nonce: bytes = b"") -> str:
        """The opaque name an estimator sees for ``public_id`` in a hidden run whose run
        nonce is ``nonce`` (a fresh one per run: no name carries over between runs)."""
        msg = _TASK_TAG + (nonce.hex().encode() + b":" if nonce else b"") + public_id.encode()
        return "hidden-" + hmac.new(self._key, msg, hashlib.sha256).hexdigest()[:16]

    def store_key(self) -> bytes:
        """The key that authenticates a hidden results store's rows (HMAC-SHA256), derived
        from the secret; never the secret itself."""
        return hmac.new(self._key, _STORE_TAG, hashlib.sha256).digest()

    def __repr__(self) -> str:
        return f"SecretKey(fingerprint={self.fingerprint})"

    def __reduce__(self):  # a key never travels by pickle (e.g. to a worker)
        raise TypeError("a SecretKey cannot be pickled")


def keygen(path: str | Path) -> SecretKey:
    """Write a fresh key (32 random bytes, 64 hex characters) to a new file of mode 0600;
    refuses to overwrite. Returns the key."""
    p = Path(path)
    key = secrets.token_bytes(32)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SecretKeyError(f"{p} exists; a key is never overwritten") from None
    except OSError as exc:
        raise SecretKeyError(f"cannot create {p}: {exc.strerror}") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(key.hex() + "\n")
    os.chmod(p, 0o600)
    return SecretKey(key, p)
