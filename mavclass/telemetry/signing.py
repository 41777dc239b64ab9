"""MAVLink 2 message signing: keys from passphrases, signing on the sender, strict checks on the receiver.

Why this module exists: without signing, anyone who can reach the listener's
UDP port can speak for any system id. MAVLink 2 signing appends a 13-byte
block (link id, 48-bit timestamp in 10 µs units since 2015-01-01, and the
first 6 bytes of SHA-256(secret key + packet)) to every packet.

Keys (:func:`signing_key`), as MAVProxy's ``signing setup`` does it:

- 64 hexadecimal characters are taken as the raw 32-byte key;
- anything else is a passphrase and the key is SHA-256 of its UTF-8 bytes.

Sending (:func:`enable_signing`) sets ``mav.signing`` of a pymavlink
``MAVLink`` encoder: ``secret_key``, ``link_id``, ``timestamp`` (now, so a
restarted sender does not reuse old timestamps) and ``sign_outgoing``.

Receiving (:class:`SignatureVerifier`) installs itself on a pymavlink
``MAVLink`` parser. pymavlink 2.4's own ``check_signature`` records a
stream's timestamp *before* it compares the signature, so a packet signed
with a wrong key but a huge timestamp would poison the stream and make every
later honest packet look like a replay, and each forged (link, system,
component) would add an entry to its table. The verifier therefore checks the
signature first (constant-time compare) and only then applies pymavlink's
timestamp rules: per stream (link id, system id, component id) a timestamp
must grow strictly (``replay`` otherwise); a stream never seen before must be
no more than a minute behind the newest timestamp seen (``stale_timestamp``).
Rejected packets become pymavlink ``BAD_DATA`` messages whose reason starts
with one of :data:`REJECT_REASONS`, so a reader can count them by reason.
Only verified streams enter the timestamp table, which is bounded
(:data:`MAX_STREAMS`, oldest forgotten first).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import struct
import sys
import time
from collections import OrderedDict, defaultdict
from typing import Any

SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing epoch
NEW_STREAM_WINDOW = 6000 * 1000  # 60 s in 10 µs units, pymavlink's tolerance for a new stream
MAX_STREAMS = 4096
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
REJECT_REASONS = ("unsigned", "bad_signature", "replay", "stale_timestamp")
"""Reasons a verifier rejects a packet (the prefix of the BAD_DATA reason text)."""

_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")
_TS = struct.Struct("<IH")


def signing_key(text: str | bytes) -> bytes:
    """A 32-byte secret key: 64 hex characters as the raw key, else SHA-256 of the passphrase.

    A 32-byte ``bytes`` value is taken as the raw key. Raises ValueError for
    an empty key.
    """
    if isinstance(text, bytes | bytearray):
        if len(text) == 32:
            return bytes(text)
        text = bytes(text).decode("utf-8")
    if not text:
        raise ValueError("a signing key or passphrase must not be empty")
    if _HEX_KEY.fullmatch(text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def signing_timestamp(unix_time: float | None = None) -> int:
    """The MAVLink signing timestamp for ``unix_time`` (default now): 10 µs units since 2015-01-01."""
    t = time.time() if unix_time is None else unix_time
    return int(max(0.0, t - SIGNING_EPOCH) * 100_000)


def enable_signing(mav: Any, key: str | bytes, link_id: int = 0, timestamp: int | None = None) -> Any:
    """Make a pymavlink ``MAVLink`` encoder sign every packet it packs; returns ``mav``.

    ``timestamp`` defaults to now (:func:`signing_timestamp`); pymavlink adds
    one per packet signed. Several encoders on one link need distinct
    ``link_id`` only if they share a system and component id.
    """
    if not 0 <= int(link_id) <= 255:
        raise ValueError("link_id must be 0..255")
    mav.signing.secret_key = signing_key(key)
    mav.signing.link_id = int(link_id)
    mav.signing.timestamp = signing_timestamp() if timestamp is None else int(timestamp)
    mav.signing.sign_outgoing = True
    return mav


def signature_of(key: bytes, packet: bytes) -> bytes:
    """The 6-byte MAVLink 2 signature of a packet (everything before the signature itself)."""
    return hashlib.sha256(key + packet).digest()[:6]


class SignatureVerifier:
    """Accept only MAVLink 2 packets signed with ``key``, with fresh timestamps; count the rest.

    Call :meth:`install` on each pymavlink ``MAVLink`` parser that reads the
    link (again after pymavlink replaces the parser, e.g. when it switches
    protocol version): the verifier's state is shared by all of them.
    """

    def __init__(self, key: str | bytes, max_streams: int = MAX_STREAMS) -> None:
        self.key = signing_key(key)
        self.max_streams = int(max_streams)
        self.streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.newest = signing_timestamp()  # a new stream may be at most a minute behind this
        self.accepted = 0
        self.rejected: defaultdict[str, int] = defaultdict(int)
        self._installed: Any = None

    def install(self, mav: Any) -> Any:
        """Make a pymavlink ``MAVLink`` parser verify with this verifier (idempotent); returns ``mav``."""
        if mav is self._installed:
            return mav
        error = sys.modules[type(mav).__module__].MAVError  # each dialect module has its own class
        verifier = self

        def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
            reason = verifier.check(msgbuf, src_system, src_component)
            if reason is not None:
                raise error(reason)
            return True

        def unsigned(_mav: Any, msg_id: int) -> bool:
            verifier.rejected["unsigned"] += 1
            raise error(f"unsigned packet (message id {msg_id}) on a signed link")

        mav.signing.secret_key = self.key
        mav.signing.sign_outgoing = False
        mav.signing.allow_unsigned_callback = unsigned
        mav.check_signature = check_signature  # instance attribute: decode() calls self.check_signature
        self._installed = mav
        return mav

    def check(self, msgbuf: bytes | bytearray, src_system: int, src_component: int) -> str | None:
        """None if ``msgbuf`` (a whole signed packet) is acceptable, else the reason (counted)."""
        if len(msgbuf) < SIGNATURE_LEN + 12:
            return self._reject("bad_signature", "bad_signature: packet too short for a signature")
        if not hmac.compare_digest(signature_of(self.key, bytes(msgbuf[:-6])), bytes(msgbuf[-6:])):
            return self._reject("bad_signature", "bad_signature: signed with another key or altered")
        link_id = msgbuf[-13]
        low, high = _TS.unpack(bytes(msgbuf[-12:-6]))
        ts = low + (high << 32)
        stream = (link_id, src_system, src_component)
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return self._reject("replay", f"replay: signature timestamp {ts} not after {last} of this stream")
            self.streams.move_to_end(stream)
        elif ts + NEW_STREAM_WINDOW < self.newest:
            return self._reject("stale_timestamp", "stale_timestamp: new signed stream more than 60 s old")
        self.streams[stream] = ts
        if len(self.streams) > self.max_streams:
            self.streams.popitem(last=False)
        if ts > self.newest:
            self.newest = ts
        self.accepted += 1
        return None

    def _reject(self, reason: str, text: str) -> str:
        self.rejected[reason] += 1
        return text

    def counts(self) -> dict[str, int]:
        """Rejected packets by reason, plus ``accepted``."""
        out = {k: v for k, v in self.rejected.items() if v}
        out["accepted"] = self.accepted
        return out


def reject_reason(text: str) -> str | None:
    """The verifier's reason for a BAD_DATA reason text, or None if the verifier did not reject it."""
    head = text.split(":", 1)[0].split(" ", 1)[0].strip().lower()
    return head if head in REJECT_REASONS else None


class PacketSigner:
    """Sign MAVLink 2 packets that were packed without signing (a simulator's, a component's that cannot sign).

    Each packet is decoded by pymavlink and packed again, unchanged but for
    the signature block, by an encoder with signing enabled (same system and
    component id and sequence number). One signer serves several vehicles: its
    timestamp grows with every packet, so each stream's timestamps grow too.
    Packets that do not decode (or MAVLink 1 packets, which cannot carry a
    signature) are returned unchanged.
    """

    def __init__(self, key: str | bytes, link_id: int = 0, timestamp: int | None = None) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        self._encoder = enable_signing(mavlink2.MAVLink(None), key, link_id, timestamp)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True

    def sign(self, packet: bytes) -> bytes:
        """The same message(s), signed."""
        parser, enc = self._parser, self._encoder
        parser.buf, parser.buf_index = bytearray(), 0
        msgs = parser.parse_buffer(packet) or []
        parser.buf, parser.buf_index = bytearray(), 0
        out = bytearray()
        for m in msgs:
            if m.get_type() == "BAD_DATA" or packet[0] != 0xFD:
                return packet
            h = m._header
            enc.srcSystem, enc.srcComponent, enc.seq = h.srcSystem, h.srcComponent, h.seq
            out += m.pack(enc)
        return bytes(out) if out else packet


class SigningSink:
    """A packet sink (anything with ``write(bytes)``) that signs every packet before passing it on.

    ``also`` are further sinks (e.g. a .tlog recorder) given the same signed
    packets, so a recording matches what went on the wire.
    """

    def __init__(self, sink: Any, key: str | bytes, link_id: int = 0, also: tuple = ()) -> None:
        self.sink = sink
        self.also = tuple(also)
        self.signer = PacketSigner(key, link_id)

    def write(self, packet: bytes) -> object:
        signed = self.signer.sign(packet)
        for other in self.also:
            other.write(signed)
        return self.sink.write(signed)

    def close(self) -> None:
        for target in (self.sink, *self.also):
            close = getattr(target, "close", None)
            if close is not None:
                close()
