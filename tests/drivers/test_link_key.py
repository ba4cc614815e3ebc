"""The link's key file: refused unless it is a private, long enough, regular file."""

from __future__ import annotations

import hashlib
import hmac
import os
from pathlib import Path

import pytest

from drivers.link_key import MIN_KEY_BYTES, TAG_SIZE, LinkKey, load_key_file
from hal import HalConfigurationError

KEY_NAME = "backend.udp.auth_key_file"


def write_key(path: Path, data: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_a_private_key_file_gives_the_hmac_of_its_bytes(tmp_path: Path) -> None:
    secret = os.urandom(32)
    key = load_key_file(str(write_key(tmp_path / "link.key", secret)), KEY_NAME)
    message = b"forty bytes of packet, more or less...."
    assert key.tag(message) == hmac.new(secret, message, hashlib.sha256).digest()[:TAG_SIZE]
    assert key.verify(message, key.tag(message))
    assert not key.verify(message, bytes(TAG_SIZE))
    assert secret.hex() not in repr(key)


@pytest.mark.parametrize(
    ("content", "mode", "message"),
    [
        (b"", 0o600, "empty"),
        (b"x" * (MIN_KEY_BYTES - 1), 0o600, "15 bytes, too short"),
        (b"x" * 2000, 0o600, "longer than 1024 bytes"),
        (b"x" * 32, 0o640, "lets group or others read or write it"),
        (b"x" * 32, 0o604, "lets group or others read or write it"),
        (b"x" * 32, 0o620, "lets group or others read or write it"),
        (b"x" * 32, 0o666, "-rw-rw-rw-"),
    ],
)
def test_an_unusable_key_file_is_refused_naming_the_key_and_the_file(
    tmp_path: Path, content: bytes, mode: int, message: str
) -> None:
    path = write_key(tmp_path / "link.key", content, mode)
    with pytest.raises(HalConfigurationError) as err:
        load_key_file(str(path), KEY_NAME)
    text = str(err.value)
    assert KEY_NAME in text and str(path) in text and message in text
    assert "chmod 600" in text  # what would be accepted


def test_a_missing_key_file_or_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(HalConfigurationError, match="cannot open the key file"):
        load_key_file(str(tmp_path / "nope.key"), KEY_NAME)
    folder = tmp_path / "keys"
    folder.mkdir(mode=0o700)
    with pytest.raises(HalConfigurationError, match="not a regular file"):
        load_key_file(str(folder), KEY_NAME)


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")
def test_a_key_file_owned_by_another_user_is_refused(tmp_path: Path) -> None:
    path = write_key(tmp_path / "link.key", os.urandom(32))
    os.chown(path, 65534, 65534)
    with pytest.raises(HalConfigurationError, match="owned by uid 65534"):
        load_key_file(str(path), KEY_NAME)


def test_a_short_key_cannot_be_built_in_code_either() -> None:
    with pytest.raises(ValueError):
        LinkKey(b"short")
