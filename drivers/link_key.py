"""The shared secret of an authenticated link, read from a key file the service owns.

A :class:`LinkKey` computes the truncated HMAC-SHA256 tag that authenticates a datagram
(:mod:`drivers.udp_protocol` says where it goes on the wire). The key only ever
comes from a file (:func:`load_key_file`): a config holds its path, never the key, so a
config can be shared, recorded and printed without giving the link away.

The file's bytes are the key exactly as stored, a trailing newline included; make one
with ``head -c 32 /dev/urandom > link.key && chmod 600 link.key`` and copy the same file
to the far end. It is refused when it is missing, not a regular file, shorter than
:data:`MIN_KEY_BYTES` or longer than :data:`MAX_KEY_BYTES`, not owned by the user
running seatctl, or readable or writable by group or others.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat

from hal import HalConfigurationError

#: Tag length on the wire [bytes]: half of HMAC-SHA256's output, the truncation RFC 2104
#: (section 5) allows and the one IPsec uses for it (RFC 4868).
TAG_SIZE = 16

#: Shortest key accepted [bytes]: 128 bits, the tag's own strength.
MIN_KEY_BYTES = 16

#: Longest key accepted [bytes]: longer keys add nothing to HMAC, and a key path pointing
#: at some large file by mistake is better refused than hashed.
MAX_KEY_BYTES = 1024

_ALLOWED = (
    f"a regular file of {MIN_KEY_BYTES} to {MAX_KEY_BYTES} bytes, owned by the user running "
    "seatctl, readable by that user only (chmod 600)"
)


class LinkKey:
    """HMAC-SHA256 keyed with the link's secret, truncated to :data:`TAG_SIZE` bytes.

    Parameters
    ----------
    key
        The secret, at least :data:`MIN_KEY_BYTES` long.
    """

    __slots__ = ("_mac",)

    def __init__(self, key: bytes) -> None:
        if len(key) < MIN_KEY_BYTES:
            raise ValueError(f"a link key needs at least {MIN_KEY_BYTES} bytes")
        # The keyed state is computed once; each tag copies it (no key schedule per packet).
        self._mac = hmac.new(key, digestmod=hashlib.sha256)

    def tag(self, data: bytes) -> bytes:
        """The :data:`TAG_SIZE`-byte tag of ``data`` (RFC 2104, truncated to the first bytes)."""
        mac = self._mac.copy()
        mac.update(data)
        return mac.digest()[:TAG_SIZE]

    def verify(self, data: bytes, tag: bytes) -> bool:
        """True when ``tag`` is the tag of ``data`` (constant-time comparison)."""
        return hmac.compare_digest(self.tag(data), tag)

    def __repr__(self) -> str:
        return "LinkKey(<secret>)"


def load_key_file(path: str, key_name: str) -> LinkKey:
    """The key stored in the file at ``path``, after checking who may read it.

    Parameters
    ----------
    path
        The key file (relative paths from the working directory).
    key_name
        The config key that named it, for the error message.

    Raises
    ------
    HalConfigurationError
        Naming ``key_name``, the file and what is wrong with it.
    """

    def refuse(problem: str) -> HalConfigurationError:
        return HalConfigurationError(
            f"config key '{key_name}': {path}: {problem} (allowed: {_ALLOWED})"
        )

    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise refuse(f"cannot open the key file: {exc.strerror}") from exc
    try:
        # Checked on the open file, not the path: nothing can swap the file in between.
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise refuse("not a regular file")
        if info.st_uid != os.geteuid():
            raise refuse(f"owned by uid {info.st_uid}, not by uid {os.geteuid()} running seatctl")
        if info.st_mode & (stat.S_IRGRP | stat.S_IWGRP | stat.S_IROTH | stat.S_IWOTH):
            raise refuse(
                f"mode {stat.filemode(info.st_mode)} lets group or others read or write it"
            )
        data = os.read(fd, MAX_KEY_BYTES + 1)
    finally:
        os.close(fd)
    if not data:
        raise refuse("the key file is empty")
    if len(data) < MIN_KEY_BYTES:
        raise refuse(f"the key is {len(data)} bytes, too short")
    if len(data) > MAX_KEY_BYTES:
        raise refuse(f"the key file is longer than {MAX_KEY_BYTES} bytes")
    return LinkKey(data)
