"""MAVLink 2 message signing on a pymavlink connection, shared by the companion and the simulator.

The secret is 32 bytes, kept in a key file as 64 hex characters (surrounding whitespace allowed);
:func:`load_signing_key` refuses anything else with one line naming the file.

:class:`LinkSigning` turns signing on for one connection (``mavfile.setup_signing``): every
outgoing message is signed; an incoming message that is unsigned or wrongly signed (bad
signature, a replayed or stale timestamp) reaches :meth:`LinkSigning._allow`, which with
``require_signed`` drops it (pymavlink returns it as BAD_DATA "Invalid signature"), counts it in
``n_rejected`` and logs the first one, and the total at :meth:`LinkSigning.close`. RADIO_STATUS is
always let through: telemetry radios (SiK) inject it unsigned, and ArduPilot accepts it the same way.
Without ``require_signed`` such messages are accepted and counted in ``n_unsigned_accepted``.

Timestamps follow the MAVLink rule: 10 µs units since 2015-01-01 00:00 UTC, 48 bits, strictly
increasing per (link id, system, component). Here they come from the injected clock, never from
the wall clock: the clock's zero is ``clock_zero_10us`` on the signing timeline (default 0, the
signing epoch itself), :meth:`LinkSigning.tick` moves the timestamp up to the clock's, and
pymavlink adds one per message sent and raises it to any newer timestamp correctly signed by the
peer, so a link whose clock started late catches up with the autopilot's timeline at the first
signed message it hears (a receiver refuses a new stream more than a minute behind its own time).
"""

from __future__ import annotations

import logging
import string
from pathlib import Path

from pvtpp.clock import Clock
from pvtpp.fieldchecks import at_least

__all__ = [
    "KEY_BYTES",
    "MAVLINK_MSG_ID_RADIO_STATUS",
    "SIGNING_EPOCH_UNIX_S",
    "LinkSigning",
    "load_signing_key",
    "signing_timestamp_10us",
]

log = logging.getLogger(__name__)

KEY_BYTES = 32
#: 2015-01-01 00:00:00 UTC in Unix seconds: the signing timestamp's zero
SIGNING_EPOCH_UNIX_S = 1_420_070_400
MAVLINK_MSG_ID_RADIO_STATUS = 109
_NS_PER_10US = 10_000


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte secret in ``path`` (64 hex characters); ValueError in one line naming the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii", errors="replace").strip()
    except OSError as exc:
        raise ValueError(f"signing key file {p}: cannot read it: {exc.strerror}") from None
    if len(text) != 2 * KEY_BYTES or any(c not in string.hexdigits for c in text):
        raise ValueError(
            f"signing key file {p}: expected {2 * KEY_BYTES} hex characters (a 32-byte secret), "
            f"got {len(text)} characters{'' if all(c in string.hexdigits for c in text) else ' with non-hex ones'}"
        )
    return bytes.fromhex(text)


def signing_timestamp_10us(clock: Clock, clock_zero_10us: int = 0) -> int:
    """The signing timestamp of ``clock``'s now: 10 µs units since 2015-01-01 (the clock's zero at ``clock_zero_10us``)."""
    return clock_zero_10us + clock.now_ns() // _NS_PER_10US


class LinkSigning:
    """Signing for one pymavlink connection (see the module docstring)."""

    def __init__(
        self,
        key: bytes,
        clock: Clock,
        *,
        link_id: int,
        require_signed: bool = True,
        clock_zero_10us: int = 0,
        name: str = "link",
    ) -> None:
        if len(key) != KEY_BYTES:
            raise ValueError(f"a MAVLink signing key is {KEY_BYTES} bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"signing link_id must be 0..255, got {link_id}")
        at_least("clock_zero_10us", clock_zero_10us, 0)
        self.key = key
        self.clock = clock
        self.link_id = link_id
        self.require_signed = require_signed
        self.clock_zero_10us = clock_zero_10us
        self.name = name
        self.n_rejected = 0
        self.n_unsigned_accepted = 0
        self._signing = None  # the connection's MAVLinkSigning state, once installed

    def install(self, conn) -> None:
        """Turn signing on for ``conn`` (a pymavlink ``mavfile``)."""
        conn.setup_signing(
            self.key,
            sign_outgoing=True,
            allow_unsigned_callback=self._allow,
            initial_timestamp=signing_timestamp_10us(self.clock, self.clock_zero_10us),
            link_id=self.link_id,
        )
        self._signing = conn.mav.signing

    def share_with(self, mav) -> None:
        """Make another encoder on the same connection (a second system id) sign with this state."""
        if self._signing is None:
            raise RuntimeError("LinkSigning.share_with before install")
        mav.signing = self._signing

    def tick(self) -> None:
        """Move the next timestamp up to the clock's (never down: timestamps only increase)."""
        if self._signing is not None:
            now = signing_timestamp_10us(self.clock, self.clock_zero_10us)
            self._signing.timestamp = max(self._signing.timestamp, now)

    def _allow(self, mav, msg_id: int) -> bool:
        """pymavlink's callback for an unsigned or wrongly signed message: accept it or not."""
        if msg_id == MAVLINK_MSG_ID_RADIO_STATUS:
            return True
        if not self.require_signed:
            self.n_unsigned_accepted += 1
            return True
        self.n_rejected += 1
        if self.n_rejected == 1:
            log.warning(
                "%s: dropped an unsigned or wrongly signed MAVLink message (id %d); the rest are "
                "counted and their total logged when the link closes",
                self.name,
                msg_id,
            )
        return False

    def close(self) -> None:
        """Log how many messages signing dropped (or let through unsigned)."""
        if self.n_rejected:
            log.warning(
                "%s: %d unsigned or wrongly signed MAVLink messages dropped", self.name, self.n_rejected
            )
        if self.n_unsigned_accepted:
            log.info(
                "%s: %d unsigned MAVLink messages accepted (require_signed off)",
                self.name,
                self.n_unsigned_accepted,
            )
