"""The gateway's serial port: opened, and reopened when lost, with exponential backoff.

:class:`PortKeeper` owns the :class:`gateway.transport.SerialTransport` of one gateway run.
A port that cannot be opened (absent, refused) is retried after the backoff's delay, logged
once per backoff step, not per retry; a port lost while open is reopened the same way,
unless the gateway is stopping (the loss is then only logged, at INFO). A
:class:`valter.line.LineRefused`, at open or when lost (the port is locked by another
process; a raw /dev/pts/N, whose number the next pty gets), and a ``pty://LINK`` whose
link may not be taken (a file, or another live process's link: ValueError) are final:
logged as an ERROR, kept in :attr:`PortKeeper.failure`, and the gateway is told to stop
(it then exits 1). The gateway is told when the port opened (it starts the link) and
when it was lost (the link and any ALTER session are gone with it)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from gateway.bookkeeping import Bookkeeping
from gateway.config import GatewayConfig
from gateway.transport import Backoff, SerialTransport
from valter.line import LineError, LineRefused


class PortKeeper:
    """``reader(data, read_ns)`` gets what the port reads; ``opened()`` runs once the port
    is open, ``lost(reason)`` when it was lost; ``stopping()`` says not to reopen;
    ``stop(reason)`` ends the run when the port is refused for good."""

    def __init__(
        self,
        config: GatewayConfig,
        books: Bookkeeping,
        reader: Callable[[bytes, int], None],
        opened: Callable[[], None],
        lost: Callable[[str], None],
        stopping: Callable[[], bool],
        stop: Callable[[str], None],
    ) -> None:
        self.config = config
        self.books = books
        self.transport: SerialTransport | None = None
        self._reader, self._opened, self._lost, self._stopping = reader, opened, lost, stopping
        self._stop = stop
        #: why the port was refused for good (None while it is not)
        self.failure: str | None = None
        self._backoff = Backoff(config.reopen_initial_s, config.reopen_max_s)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._connecting: asyncio.Task | None = None

    def open(self, loop: asyncio.AbstractEventLoop, wait_s: float = 0.0) -> None:
        """Start opening the port on ``loop`` after ``wait_s`` (s)."""
        self._loop = loop
        self._connecting = loop.create_task(self._connect(wait_s))

    def cancel(self) -> None:
        """Stop any opening under way."""
        if self._connecting is not None:
            self._connecting.cancel()

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    async def _connect(self, wait_s: float) -> None:
        await asyncio.sleep(wait_s)
        port = self.config.port
        while True:
            try:
                self.transport = SerialTransport(
                    self._loop, port, self.config.baud, self._reader, self._on_lost
                )
                break
            except (LineRefused, ValueError) as exc:  # ValueError: a pty link not ours to take
                self._refused(str(exc))
                return
            except OSError as exc:  # valter.line.LineError: absent or refused, may come back
                self.books.count("port_open_failures")
                delay, step = self._backoff.failed()
                if step:
                    msg = f"cannot open {port}: {exc}; retrying in {delay:g} s"
                    self.books.event("port", msg, logging.WARNING)
                await asyncio.sleep(delay)
        self._backoff.opened()
        self.books.count("port_opened")
        self.books.event("port", f"opened {port}")
        self._opened()

    def _on_lost(self, error: LineError) -> None:
        self.books.count("port_lost")
        self.transport = None
        lost = f"lost {self.config.port}: {error}"
        if self._stopping():  # the controller closing after the gateway's stop: no news
            self.books.event("port", f"{lost} (the gateway is stopping)")
            self._lost(str(error))
            return
        if isinstance(error, LineRefused):
            self._refused(lost)
            self._lost(str(error))
            return
        wait_s, step = self._backoff.lost()
        if step:
            self.books.event("port", f"{lost}; reopening in {wait_s:g} s", logging.WARNING)
        self._lost(str(error))
        self.open(self._loop, wait_s)

    def _refused(self, reason: str) -> None:
        self.failure = reason
        self.books.count("port_refused")
        self.books.event("port", reason, logging.ERROR)
        self._stop(reason)
