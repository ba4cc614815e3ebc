"""A minimal socketcand server that joins a TCP client to an in-process virtual CAN channel.

python-can's ``virtual`` interface only connects buses inside one process. A host that
must run in its own process (to be killed with SIGKILL while the fake board watches)
opens python-can's ``socketcand`` interface instead, and this server relays its frames to
and from the fake board's virtual channel. Only the part of the socketcand protocol the
python-can client uses in raw mode is served:

``< hi >`` (server greeting), ``< open CHANNEL >`` -> ``< ok >``, ``< rawmode >`` -> ``< ok >``,
then ``< send ID LEN B0 B1 ... >`` from the client and ``< frame ID SECS.USECS HEX >`` from
the server. One client at a time, on 127.0.0.1 only.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time

import can


class SocketcandServer:
    """Serve ``channel`` of the in-process ``virtual`` interface over socketcand.

    Parameters
    ----------
    channel
        The virtual channel the fake board sits on.
    port
        TCP port on 127.0.0.1; 0 picks a free one (see :attr:`port`).
    """

    def __init__(self, channel: str, port: int = 0) -> None:
        self.channel = channel
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(1)
        self._listener.settimeout(0.1)
        self.port = int(self._listener.getsockname()[1])
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.clients = 0
        self.frames_in = 0
        self.frames_out = 0

    def start(self) -> None:
        """Accept clients in a daemon thread."""
        self._thread = threading.Thread(target=self._accept_loop, name="socketcand", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop accepting and drop the client."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self._listener.close()

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.clients += 1
            with contextlib.suppress(OSError):
                self._serve(conn)
            conn.close()

    @staticmethod
    def _expect(conn: socket.socket, prefix: str) -> str:
        data = b""
        while b">" not in data:
            chunk = conn.recv(256)
            if not chunk:
                raise ConnectionError("client left during the handshake")
            data += chunk
        text = data.decode("ascii", "replace").strip()
        if not text.startswith(prefix):
            raise ConnectionError(f"expected {prefix!r}, got {text!r}")
        return text

    def _serve(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(5.0)
        conn.sendall(b"< hi >")
        self._expect(conn, "< open ")
        conn.sendall(b"< ok >")
        self._expect(conn, "< rawmode")
        conn.sendall(b"< ok >")
        # The client reads each handshake reply with one recv() and compares it whole; a
        # frame sent right behind the last "< ok >" could share its TCP segment.
        time.sleep(0.05)
        conn.settimeout(0.05)
        bus = can.Bus(interface="virtual", channel=self.channel)
        done = threading.Event()
        writer = threading.Thread(target=self._to_client, args=(conn, bus, done), daemon=True)
        writer.start()
        try:
            self._from_client(conn, bus)
        finally:
            done.set()
            writer.join(2.0)
            bus.shutdown()

    def _from_client(self, conn: socket.socket, bus: can.BusABC) -> None:
        buffer = ""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            if not chunk:
                return  # the client is gone (closed, or killed: the kernel closes for it)
            buffer += chunk.decode("ascii", "replace")
            while True:
                start = buffer.find("<")
                end = buffer.find(">", start)
                if start < 0 or end < 0:
                    break
                self._client_message(buffer[start + 1 : end].split(), bus)
                buffer = buffer[end + 1 :]

    def _client_message(self, words: list[str], bus: can.BusABC) -> None:
        if len(words) < 3 or words[0] != "send":
            return
        try:
            arbitration_id = int(words[1], 16)
            length = int(words[2], 16)
            data = bytes(int(b, 16) for b in words[3 : 3 + length])
        except ValueError:
            return
        msg = can.Message(arbitration_id=arbitration_id, data=data,
                          is_extended_id=len(words[1]) > 3)  # fmt: skip
        with contextlib.suppress(can.CanError):
            bus.send(msg)
            self.frames_in += 1

    def _to_client(self, conn: socket.socket, bus: can.BusABC, done: threading.Event) -> None:
        while not done.is_set() and not self._stop.is_set():
            msg = bus.recv(timeout=0.05)
            if msg is None or msg.is_error_frame:
                continue
            ident = (f"{msg.arbitration_id:08X}" if msg.is_extended_id
                     else f"{msg.arbitration_id:03X}")  # fmt: skip
            text = f"< frame {ident} {msg.timestamp:.6f} {bytes(msg.data).hex().upper()} >"
            try:
                conn.sendall(text.encode("ascii"))
            except OSError:
                return
            self.frames_out += 1
