"""The scaffold every incremental byte-stream parser here shares (no protocol in it)."""
from typing import Dict, List, Tuple


class StreamParser:
    """
    A byte buffer, the garbage counters and the never-raising ``feed``.

    Subclasses implement ``_parse() -> list``: take what they can from ``self._buf``
    (finding the next header with :meth:`_sync`, dropping garbage with :meth:`_skip` and
    counting ``resyncs``), keep any partial packet in it, and return the completed
    packets. ``feed`` accepts anything; what is not bytes-like is ignored, so no input can
    raise.
    """

    #: counter attributes :meth:`stats` reports, besides ``resyncs`` and ``dropped_bytes``
    COUNTERS: Tuple[str, ...] = ()

    def __init__(self):
        self._buf = bytearray()
        self.resyncs = 0
        self.dropped_bytes = 0

    def reset(self) -> None:
        """Forget any partial packet (e.g. after a reconnect)."""
        self._buf.clear()

    @property
    def pending(self) -> int:
        """Bytes kept for a packet not complete yet."""
        return len(self._buf)

    def _skip(self, n: int) -> None:
        del self._buf[:n]
        self.dropped_bytes += n

    def stats(self) -> Dict[str, int]:
        """Counters for diagnostics."""
        names = self.COUNTERS + ('resyncs', 'dropped_bytes')
        return {name: getattr(self, name) for name in names}

    def _sync(self, header: bytes) -> bool:
        """
        Drop the bytes before the first ``header`` (one resync).

        :returns: True when the buffer now starts with ``header``; False when there is
            none, after dropping all but a tail that may be the start of one.
        """
        buf = self._buf
        start = buf.find(header)
        if start < 0:
            keep = next((k for k in range(len(header) - 1, 0, -1)
                         if buf[-k:] == header[:k]), 0)
            if len(buf) > keep:
                self.resyncs += 1
                self._skip(len(buf) - keep)
            return False
        if start > 0:
            self.resyncs += 1
            self._skip(start)
        return True

    def _whole_packet_later(self, header: bytes, packet_end, chain: int = 1) -> int:
        """
        Find a whole valid packet after the packet begun at the buffer's start; its offset.

        For a parser whose packet at the start is not complete yet: a garbage "header"
        (noise, a packet cut by a reconnect) can declare a length that swallows the real
        packets behind it until that many bytes have come. ``packet_end(k)`` is the end of
        a whole packet with a good checksum starting at ``k`` (else 0). A later header
        that starts ``chain`` such packets back to back says the first one is garbage:
        the parser skips to it then, not a bogus length later. ``chain`` 2 is for a
        protocol without byte stuffing, whose real packet may hold a valid-looking packet
        in its params (a second one right after it is not a coincidence). The headers
        before the offset returned were each tried here, so skipping to it is what skipping
        one byte at a time would reach, without trying them again.

        :returns: the offset (> 0), or 0 when there is none.
        """
        buf = self._buf
        k = buf.find(header, 1)
        while k >= 0:
            end, n = k, 0
            while n < chain and buf.startswith(header, end):
                end = packet_end(end)
                if not end:
                    break
                n += 1
            if n >= chain:
                return k
            k = buf.find(header, k + 1)
        return 0

    def feed(self, data: bytes) -> List:
        """Consume ``data``; return the packets it completed (possibly none)."""
        try:
            self._buf += bytes(data)
        except (TypeError, ValueError):
            return []
        return self._parse()
