"""The Due's native USB port, emulated on a pseudo-terminal.

The master side of a pty is the device; its slave is published as a stable symlink
(``port``), the way udev gives the real Due a ``/dev/bench_due`` name: the driver opens it
with pyserial exactly like ``/dev/ttyACM0``.

USB model, after ArduinoCore-sam (``cores/arduino/USB/CDC.cpp`` ``Serial_::write``,
``USB/USBCore.cpp`` ``USBD_Send`` and ``USB_ISR``, ``system/libsam/source/uotghs_device.c``
``UDD_Send``): a write is dropped unless the device is configured (``_usbConfiguration``) and
the host has the port open (``lineState``); otherwise it goes out in 512-byte packets, each
``UDD_Send`` first spinning until one of the IN endpoint's two banks (``EP_TYPE_BULK_IN``,
``uotghs_device.h``) is free.  Only a bus reset (``USB_ISR``, End of Reset) clears the
configuration and the VBUS interrupt is disabled (``UDD_Attach``), so a pulled cable leaves
both set: two packets fill the banks and the next write spins for ever.  A board reset
clears the configuration (the core attaches again from ``main.cpp``), so with the cable
still out later writes are dropped, and with it in the host sees the device re-enumerate
(a fresh pty).  The pty cannot tell a closed port from a host that does not read, so a full
pty drops output (as a closed port would); the hang is injected explicitly
(:meth:`UsbCdcPort.set_host_takes_in`).
"""

from __future__ import annotations

import contextlib
import os
import select
import time
import tty
from pathlib import Path

#: USB full-speed/high-speed CDC packet and the IN endpoint's banks (uotghs_device.h).
EPX_SIZE = 512
IN_BANKS = 2


class UsbCdcPort:
    """The Due's SerialUSB as a pty: enumeration, the IN endpoint's banks, a hung UDD_Send."""

    def __init__(self, port: str) -> None:
        self.port = port  #: the symlink the host opens
        self.connection = 0  #: 1 for the first pty, +1 after each re-plug or re-enumeration
        self._master: int | None = None
        self._slave: int | None = None
        self.configured = False  #: ``_usbConfiguration`` set (enumerated)
        self.host_takes_in = True  #: the host takes IN packets (cable in, port serviced)
        self._in_banks = 0  #: packets held in the IN endpoint's banks
        self._held: list[bytes] = []  #: those packets, and writes queued behind a blocked one
        self.blocked_since: float | None = None  #: the loop spins in UDD_Send since then

    @property
    def plugged_in(self) -> bool:
        """The pty (the cable) is there."""
        return self._master is not None

    # ------------------------------------------------------------------ plugging
    def plug_in(self) -> None:
        """A fresh pty at ``port``; enumeration: bus reset, then SET_CONFIGURATION."""
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        link = Path(self.port)
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        link.symlink_to(os.ttyname(slave))
        self.connection += 1
        # The host takes IN packets again.
        self.configured, self.host_takes_in = True, True
        self._in_banks, self._held = 0, []

    def unplug(self) -> None:
        """Remove the pty and its port."""
        with contextlib.suppress(FileNotFoundError):
            Path(self.port).unlink()
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def pull_cable(self) -> None:
        """The port goes; no bus reset: still configured, lineState kept."""
        self.unplug()
        self.host_takes_in = False

    def board_reset(self) -> None:
        """The Due reset: configuration cleared, enumerated again if plugged in."""
        self.configured = self.plugged_in
        self.blocked_since = None
        self._in_banks, self._held = 0, []

    # ------------------------------------------------------------------ data
    def read(self, timeout: float) -> bytes | None:
        """Bytes from the host within ``timeout`` [s] (None: nothing to read)."""
        # _master is None only after close(), and nothing reads a closed pty.
        readable, _, _ = select.select([self._master], [], [], timeout)  # type: ignore[type-var]  # open: see above
        if not readable:
            return None
        return os.read(self._master, 4096)  # type: ignore[arg-type]  # open: see above

    def raw_write(self, data: bytes) -> None:
        """Bytes on the wire as they are (fault injection)."""
        if self._master is None:
            return
        with contextlib.suppress(OSError):  # a full pty: nobody reading, output dropped
            os.write(self._master, data)

    def write(self, data: bytes) -> bool:
        """The firmware's SerialUSB.write (CDC.cpp Serial_::write -> USBD_Send -> UDD_Send);
        True when the write started spinning in UDD_Send (a new hang)."""
        if not self.configured:
            return False  # USBD_Send: not configured, nothing sent
        hang = False
        for i in range(0, len(data), EPX_SIZE):
            hang = self._udd_send(data[i : i + EPX_SIZE]) or hang
        return hang

    def _udd_send(self, packet: bytes) -> bool:
        """One UDD_Send: wait for a free IN bank (TXINI), then hand the packet over; True when
        it starts to spin."""
        hang = False
        if self.blocked_since is not None or (
            self._in_banks >= IN_BANKS and not self.host_takes_in
        ):
            if self.blocked_since is None:
                self.blocked_since = time.monotonic()  # spins on TXINI from here
                hang = True
            self._held.append(packet)
        elif self.host_takes_in:
            self.raw_write(packet)
        else:
            self._in_banks += 1
            self._held.append(packet)
        return hang

    def set_host_takes_in(self, takes: bool) -> None:
        """The host stops (False) or resumes (True) taking IN packets, the port left open."""
        self.host_takes_in = takes
        self.unblock()

    def unblock(self) -> None:
        """The host takes IN packets: the banks drain and a spinning UDD_Send returns."""
        if not self.host_takes_in:
            return
        held, self._held, self._in_banks = self._held, [], 0
        for packet in held:
            self.raw_write(packet)
        self.blocked_since = None
