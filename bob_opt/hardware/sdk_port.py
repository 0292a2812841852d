"""dynamixel-sdk, adapted: a port whose timing is the bus clock's, a packet handler that
takes a status packet as an answer only when its length fits the question, and a sync
read that keeps every servo's result and error byte (Fast Sync Read too)."""

from __future__ import annotations

from bob_opt.hardware.protocol import _STUFF, crc16

_STUFFED = _STUFF + b"\xfd"


def _sdk():
    """dynamixel-sdk, imported when first needed."""
    import dynamixel_sdk as sdk

    return sdk


def make_classes():
    """(Port, Packets, SyncRead): the SDK's classes, adapted (built on first use, so
    that importing this module does not import the SDK)."""
    sdk = _sdk()
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    class Port(sdk.PortHandler):
        """PortHandler whose reply waits, reads, writes and input clearing are the
        clock's (:mod:`bob_opt.hardware.clock`): wall-clock on a real port, simulated on
        the emulated arm. The reply timeout is the wire time plus twice the adapter's
        latency plus 2 ms, as the SDK's, with the configured latency."""

        def __init__(self, port_name, clock):
            super().__init__(port_name)
            self.clock = clock
            self.latency_ms = 16.0
            #: The clock's time [s] of the last byte sent or received (None: none yet),
            #: and the longest quiet time [s] between two since :meth:`take_quiet`.
            self.last_activity = None
            self.longest_quiet = 0.0

        def setPacketTimeout(self, packet_length):  # noqa: N802 (SDK name)
            wire = self.tx_time_per_byte * packet_length  # [ms]
            self.clock.begin_timeout(self, wire + 2 * self.latency_ms + 2.0, wire)

        def setPacketTimeoutMillis(self, msec):  # noqa: N802 (SDK name)
            self.clock.begin_timeout(self, msec)

        def isPacketTimeout(self):  # noqa: N802 (SDK name)
            return self.clock.timed_out(self)

        def readPort(self, length):  # noqa: N802 (SDK name)
            data = self.clock.read(self, length)
            if data:
                self.last_activity = self.clock.now()
            return data

        def writePort(self, packet):  # noqa: N802 (SDK name)
            now = self.clock.now()
            if self.last_activity is not None:
                self.longest_quiet = max(self.longest_quiet, now - self.last_activity)
            self.last_activity = now
            return self.clock.write(self, bytes(packet))

        def take_quiet(self) -> float:
            """The host's longest quiet time on the bus [s] since the last call: between
            two transmits, or from the last byte to now; then counting starts again."""
            quiet = self.longest_quiet
            if self.last_activity is not None:
                quiet = max(quiet, self.clock.now() - self.last_activity)
            self.longest_quiet = 0.0
            return quiet

        def clearPort(self):  # noqa: N802 (SDK name)
            self.clock.clear(self)

        def closePort(self):  # noqa: N802 (SDK name)
            if self.ser is not None and self.is_open:
                self.clock.close(self)
            super().closePort()

    class Packets(Protocol2PacketHandler):
        """The SDK's protocol 2.0 handler, taking a status packet as the answer only when
        its length fits the question; one that does not is a corrupt reply, and the
        line must be quiet before the next transaction (it may be a late answer to an
        earlier one)."""

        # The SDK's CRC and stuffing, unchanged in what they compute, without their
        # per-call costs: updateCRC builds its 256-entry table on every call, and the
        # stuffing passes loop over every byte (and addStuffing allocates 1 KiB) even
        # when, as almost always, there is nothing to stuff.
        def updateCRC(self, crc_accum, data_blk_ptr, data_blk_size):  # noqa: N802 (SDK name)
            return crc16(data_blk_ptr[:data_blk_size], crc_accum)

        def addStuffing(self, packet):  # noqa: N802 (SDK name)
            if packet.count(0xFD) == 1:  # the header's alone (a list's count is in C)
                return packet
            length = packet[5] | (packet[6] << 8)
            if _STUFF not in bytes(packet[5:5 + length]):  # no FF FF FD before a body byte
                return packet
            return super().addStuffing(packet)

        def removeStuffing(self, packet):  # noqa: N802 (SDK name)
            if packet.count(0xFD) == 1:
                return packet
            length = packet[5] | (packet[6] << 8)
            if _STUFFED not in bytes(packet[5:6 + length]):
                return packet
            return super().removeStuffing(packet)

        def _fits(self, port, rxpacket, expected: int) -> bool:
            # the length field: the SDK's removeStuffing corrects it but leaves the
            # list as long as it was on the wire
            if (rxpacket[5] | (rxpacket[6] << 8)) + 7 == expected:
                return True
            port.clock.expect_stale()
            return False

        def txRxPacket(self, port, txpacket):  # noqa: N802 (SDK name)
            rxpacket, result, error = super().txRxPacket(port, txpacket)
            if result == sdk.COMM_SUCCESS and rxpacket is not None:
                instruction = txpacket[7]
                if instruction == sdk.INST_READ:
                    expected = 11 + (txpacket[10] | (txpacket[11] << 8))
                elif instruction == sdk.INST_PING:
                    expected = 14
                else:
                    expected = 11
                if not self._fits(port, rxpacket, expected):
                    return rxpacket, sdk.COMM_RX_CORRUPT, 0
            return rxpacket, result, error

        def readRx(self, port, dxl_id, length):  # noqa: N802 (SDK name)
            result = sdk.COMM_TX_FAIL
            while True:
                rxpacket, result = self.rxPacket(port, False)
                if result != sdk.COMM_SUCCESS or rxpacket[4] == dxl_id:
                    break
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            if not self._fits(port, rxpacket, 11 + length):
                return [], sdk.COMM_RX_CORRUPT, 0
            return rxpacket[9:9 + length], result, rxpacket[8]

        def fastSyncReadRx(self, port, dxl_id, length):  # noqa: N802 (SDK name)
            rxpacket, result = self.rxPacket(port, True)
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            if rxpacket[4] != dxl_id or not self._fits(port, rxpacket, 8 + length):
                return [], sdk.COMM_RX_CORRUPT, 0
            return rxpacket[8:8 + length], result, rxpacket[8]

    class SyncRead(sdk.GroupSyncRead):
        """GroupSyncRead that reads every servo's reply even after one fails, and keeps
        each reply's result and error byte (the SDK's own discards the error byte);
        the same for Fast Sync Read (:meth:`fast_read`)."""

        def rxPacket(self):  # noqa: N802 (SDK name)
            self.results, self.errors = {}, {}
            overall = sdk.COMM_SUCCESS
            for dxl_id in self.data_dict:
                data, result, error = self.ph.readRx(self.port, dxl_id, self.data_length)
                self.results[dxl_id], self.errors[dxl_id] = result, error
                if result == sdk.COMM_SUCCESS and len(data) == self.data_length:
                    self.data_dict[dxl_id] = data
                else:
                    self.results[dxl_id] = result if result != sdk.COMM_SUCCESS else sdk.COMM_RX_CORRUPT
                    overall = self.results[dxl_id]
            self.last_result = overall == sdk.COMM_SUCCESS
            return overall

        def fast_read(self):
            """One Fast Sync Read: each servo's part of the one status packet."""
            result = self.fastSyncReadTxPacket()
            self.results, self.errors = {}, {}
            if result == sdk.COMM_SUCCESS:
                part = self.data_length + 4  # error, id, data, crc
                raw, result, _ = self.ph.fastSyncReadRx(self.port, sdk.BROADCAST_ID,
                                                        part * len(self.data_dict))
                for k in range(0, len(raw) - part + 1, part):
                    dxl_id = raw[k + 1]
                    if dxl_id in self.data_dict:
                        self.data_dict[dxl_id] = raw[k + 2:k + 2 + self.data_length]
                        self.results[dxl_id], self.errors[dxl_id] = sdk.COMM_SUCCESS, raw[k]
            for dxl_id in self.data_dict:
                if dxl_id not in self.results:
                    self.results[dxl_id] = result if result != sdk.COMM_SUCCESS else sdk.COMM_RX_CORRUPT
            self.last_result = all(r == sdk.COMM_SUCCESS for r in self.results.values())
            return sdk.COMM_SUCCESS if self.last_result else result

        def isAvailable(self, dxl_id, address, data_length):  # noqa: N802 (SDK name)
            if getattr(self, "results", {}).get(dxl_id) != sdk.COMM_SUCCESS:
                return False
            if address < self.start_address or self.start_address + self.data_length - data_length < address:
                return False
            return True

    return Port, Packets, SyncRead
