"""Authenticated LCM streams: the per-rig key, the signed_t envelope, and the receiver's checks.

A safety-relevant channel (``auth = 1`` in channels.csv) carries each message inside a
``signed_t`` envelope on the same channel. The tag is HMAC-SHA256 with the rig's key over the
channel's full name and the envelope's own LCM encoding up to the tag (fingerprint, utime,
sender_id, counter, len, payload), so nothing of it can change without the tag failing. A
receiver refuses, before the payload is decoded:

* ``untagged``: not an envelope (a plain message, another rig's old software, a test script);
* ``bad_tag``: the tag does not match (another key: a second rig; or the bytes were changed);
* ``stale``: its time is more than ``window_s`` from the receiver's clock (an old log played back);
* ``replayed``: its counter is not above the last one taken from that sender on that channel
  (a copy sent again, or one overtaken by a later message);
* ``malformed``: an envelope whose length fields do not add up.

The design and the reasons are in docs/security.md, what this does and does not protect in
docs/threat_model.md. The Bus (ards.lcm_bus) uses this module; nothing else signs or checks.
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import struct
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

from ards import channels

KEY_BYTES = 32
TAG_BYTES = 32
WINDOW_S = 2.0  # wall-clock skew + delivery a receiver tolerates (chrony/timesyncd keep ~ms)
REASONS = ("untagged", "bad_tag", "stale", "replayed", "malformed")
UNTAGGED_SENDER = -1  # the sender of a message that names none
# signed_t's LCM encoding up to the payload: fingerprint, utime, sender_id, counter, len. Packed
# here in one call rather than through the generated class (an object and a BytesIO per FORCE
# sample); tests/test_auth.py checks that the generated signed_t decodes it field for field.
_HEADER = struct.Struct(">8sqqqi")
PAYLOAD_START = _HEADER.size

Signed = channels.message_class("signed_t")
FINGERPRINT: bytes = Signed._get_packed_fingerprint()


class AuthError(RuntimeError):
    """A key file cannot be used (missing, unreadable, readable by others, malformed)."""


# ---- keys -----------------------------------------------------------------------------------


def generate_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def key_id(key: bytes) -> str:
    """A short name of a key that does not reveal it: compare the Pi's and the host's."""
    import hashlib

    return hashlib.sha256(b"ards key id\0" + key).hexdigest()[:12]


def write_key_file(path: str | Path, key: bytes | None = None, *, force: bool = False) -> Path:
    """Write a key (a new random one by default) as hex, mode 0600, created so that no other
    user can read it even for a moment; refuses to replace a key unless ``force``."""
    path = Path(path)
    key = key if key is not None else generate_key()
    if len(key) != KEY_BYTES:
        raise AuthError(f"a key is {KEY_BYTES} bytes, not {len(key)}")
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise AuthError(f"{path} exists: a rig key is replaced only with --force") from None
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)  # O_TRUNC keeps an old file's mode
        f.write(key.hex() + "\n")
    return path


def load_key_file(path: str | Path) -> bytes:
    """The key in ``path``; refuses a file that group or others may read (one-line reason)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise AuthError(f"key file {path}: {exc.strerror} (make one with `ards keygen`)") from None
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise AuthError(
            f"key file {path} is readable by group or others (mode {mode:04o}): chmod 600 {path}"
        )
    try:
        key = bytes.fromhex(path.read_text().strip())
    except ValueError:
        raise AuthError(f"key file {path}: not a hex key (write one with `ards keygen`)") from None
    except OSError as exc:
        raise AuthError(f"key file {path}: {exc.strerror}") from None
    if len(key) != KEY_BYTES:
        raise AuthError(f"key file {path}: {len(key)} bytes, expected {KEY_BYTES}")
    return key


# ---- signing and checking -------------------------------------------------------------------


class _Mac:
    """HMAC-SHA256 under one key, the channel name absorbed once per channel: each message then
    costs a copy of a keyed state and one update (OpenSSL 3 spends more on setting up an HMAC
    than on hashing a FORCE sample; ``hmac.digest`` per message was 1.5x the CPU here)."""

    def __init__(self, key: bytes) -> None:
        self._keyed = hmac.new(key, digestmod="sha256")
        self._per_channel: dict[str, hmac.HMAC] = {}

    def __call__(self, full_channel: str, signed_part: bytes) -> bytes:
        state = self._per_channel.get(full_channel)
        if state is None:
            state = self._per_channel[full_channel] = self._keyed.copy()
            state.update(full_channel.encode() + b"\0")
        h = state.copy()
        h.update(signed_part)
        return h.digest()


def _parse(data: bytes) -> tuple[str | None, int, int, int]:
    """(reason it is not a well-formed envelope or None, utime, sender, counter)."""
    if len(data) < 8 or data[:8] != FINGERPRINT:
        return "untagged", 0, UNTAGGED_SENDER, 0
    if len(data) < _HEADER.size + TAG_BYTES:
        return "malformed", 0, UNTAGGED_SENDER, 0
    _, utime, sender, counter, n = _HEADER.unpack_from(data)
    if n < 0 or len(data) != _HEADER.size + n + TAG_BYTES:
        return "malformed", utime, sender, counter
    return None, utime, sender, counter


def payload_of(data: bytes) -> bytes:
    """The message inside an envelope, unchecked (for analysis: logs, replay, export); anything
    that is not an envelope is returned as it is."""
    reason, *_ = _parse(data)
    return data[_HEADER.size : -TAG_BYTES] if reason is None else data


class Authenticator:
    """One Bus's signer and checker. ``key=None`` is the insecure bench mode: messages go out
    plain and anything comes in (envelopes unwrapped unchecked)."""

    def __init__(
        self,
        key: bytes | None,
        *,
        clock: Callable[[], float] | None = None,
        window_s: float = WINDOW_S,
        origin: str = "",
    ) -> None:
        self.key = key
        self._mac = _Mac(key) if key is not None else None
        self.clock = clock  # None: the Bus sets it (its own clock on memq://, else wall clock)
        self.window_s = window_s
        self.origin = origin  # where the key came from, for status lines
        self.sender_id = secrets.randbits(63)
        self._counter = 0
        self._last: tuple[str, bytes] = ("", b"")
        self._last_verdict: tuple[str | None, int, int] = ("untagged", UNTAGGED_SENDER, 0)

    @classmethod
    def ephemeral(cls, clock: Callable[[], float] | None = None) -> Authenticator:
        """A key that lives in memory only (memq:// runs, self round trips)."""
        return cls(generate_key(), clock=clock, origin="ephemeral")

    @classmethod
    def from_key_file(
        cls, path: str | Path, clock: Callable[[], float] | None = None
    ) -> Authenticator:
        return cls(load_key_file(path), clock=clock, origin=str(path))

    @classmethod
    def insecure(cls) -> Authenticator:
        return cls(None, origin="insecure")

    @property
    def secure(self) -> bool:
        return self.key is not None

    def note(self) -> str:
        """What status lines show: loud while authentication is off."""
        return "auth on" if self.secure else "INSECURE: authentication off (--insecure)"

    def sign(self, full_channel: str, payload: bytes) -> bytes:
        if self.key is None:
            return payload
        assert self.clock is not None, "the Bus sets the clock"
        self._counter += 1
        head = _HEADER.pack(
            FINGERPRINT,
            int(self.clock() * 1e6),
            self.sender_id,
            self._counter,
            len(payload),
        )
        signed = head + payload
        assert self._mac is not None
        return signed + self._mac(full_channel, signed)

    def check(self, full_channel: str, data: bytes) -> tuple[str | None, int, int]:
        """(refusal reason or None, sender, counter) of one received packet; the replay check
        (is the counter new?) is the caller's, per subscription."""
        if self._mac is None:
            return None, UNTAGGED_SENDER, 0
        if self._last == (full_channel, data):  # the same packet, another subscription
            return self._last_verdict
        reason, utime, sender, counter = _parse(data)
        if reason is None:
            tag = self._mac(full_channel, data[:-TAG_BYTES])
            if not hmac.compare_digest(tag, data[-TAG_BYTES:]):
                reason = "bad_tag"
            else:
                assert self.clock is not None
                if abs(self.clock() - utime * 1e-6) > self.window_s:
                    reason = "stale"
        self._last, self._last_verdict = (full_channel, data), (reason, sender, counter)
        return reason, sender, counter

    def tag_ok(self, full_channel: str, data: bytes) -> bool:
        """The tag alone (a recorded log: its times are old by nature)."""
        if self._mac is None:
            return True
        reason, *_ = _parse(data)
        return reason is None and hmac.compare_digest(
            self._mac(full_channel, data[:-TAG_BYTES]), data[-TAG_BYTES:]
        )


class ReplayGuard:
    """The last counter taken from each sender on one subscription; a new sender (another
    process, or one restarted with a new identity) starts its own sequence."""

    MAX_SENDERS = 256  # only senders with a valid tag are ever kept

    def __init__(self) -> None:
        self._last: dict[int, int] = {}

    def take(self, sender: int, counter: int) -> bool:
        last = self._last.get(sender)
        if last is not None and counter <= last:
            return False
        if last is None and len(self._last) >= self.MAX_SENDERS:
            self._last.pop(next(iter(self._last)))
        self._last[sender] = counter
        return True


# ---- key from the command line and configs ---------------------------------------------------

KEY_ENV = "ARDS_KEY_FILE"
NO_KEY_HINT = (
    "give the rig's key with --key-file FILE (make one with `ards keygen FILE`), "
    "or --insecure for bench work"
)


def authenticator_for(
    key_file: str | None, insecure: bool, *, ephemeral_ok: bool = False
) -> Authenticator | None:
    """The Authenticator a process's options ask for; None: the Bus decides (an ephemeral key on
    memq://, and a refusal to open a network bus without a key unless ``ephemeral_ok``)."""
    if insecure:
        return Authenticator.insecure()
    key_file = key_file or os.environ.get(KEY_ENV) or None
    if key_file:
        return Authenticator.from_key_file(key_file)
    return Authenticator.ephemeral() if ephemeral_ok else None


# ---- logs -----------------------------------------------------------------------------------


def read_log(
    path: str | Path,
    suffix: str = "",
    key: bytes | None = None,
    refused: Counter[str] | None = None,
) -> Iterator[tuple[int, str, bytes]]:
    """(log time in us, registered channel name, plain message bytes) of every registered
    channel's event in an LCM log, envelopes unwrapped. With ``key``, an authenticated channel's
    event whose tag fails (another rig on the same group, a forgery) is left out and counted in
    ``refused`` per channel; without it, envelopes are unwrapped unchecked (analysis)."""
    import lcm

    reg = channels.registry()
    known = {c + suffix: c for c in reg}
    checker = Authenticator(key) if key is not None else None
    log = lcm.EventLog(str(path), "r")
    try:
        for ev in log:
            name = known.get(ev.channel)
            if name is None:
                continue
            data = ev.data
            if reg[name].authenticated:
                if checker is not None and not checker.tag_ok(ev.channel, data):
                    if refused is not None:
                        refused[name] += 1
                    continue
                data = payload_of(data)
            yield ev.timestamp, name, data
    finally:
        log.close()
