#!/usr/bin/env python3
"""A stand-in RH56DFTP for bdg-hand-bridge's tests: a pymodbus Modbus TCP server on 127.0.0.1.

It serves the holding registers of a JSON image ({"ADDR": [v, ...], ...}; only those
addresses exist, any other answers ILLEGAL_ADDRESS, as a real hand's unmapped ones would), and
takes over what the bridge writes. It knows nothing of the register map: the test says what to
serve and checks what was written.

stdout, one line each, flushed:  READY <port> | WRITE <addr> <v> ... | CLOSED
stdin commands, one per line:
  stall      answer nothing from now on (requests hang)
  exception  answer every request with exception 4 (server device failure)
  ok         answer normally again
  set ADDR V ...   change served registers
  close      stop listening and drop every connection;  reopen  listen again on the same port
  quit       exit

Needs pymodbus (pinned in .ci/run: pymodbus==3.11.2).
"""

import argparse
import asyncio
import json
import logging
import sys

from pymodbus.constants import ExcCodes
from pymodbus.datastore import ModbusServerContext
from pymodbus.datastore.context import ModbusBaseDeviceContext
from pymodbus.server import ModbusTcpServer


class Hand(ModbusBaseDeviceContext):
    """Holding registers by address; a mode that can stall or refuse."""

    def __init__(self, image):
        self.registers = {}
        for addr, values in image.items():
            for i, value in enumerate(values):
                self.registers[int(addr) + i] = value & 0xFFFF
        self.mode = "ok"

    def reset(self):
        pass

    async def _gate(self):
        if self.mode == "stall":
            await asyncio.sleep(3600)
        return ExcCodes.DEVICE_FAILURE if self.mode == "exception" else None

    async def async_getValues(self, func_code, address, count=1):
        refused = await self._gate()
        if refused is not None:
            return refused
        if func_code != 3:
            return ExcCodes.ILLEGAL_FUNCTION
        wanted = range(address, address + count)
        if any(a not in self.registers for a in wanted):
            return ExcCodes.ILLEGAL_ADDRESS
        return [self.registers[a] for a in wanted]

    async def async_setValues(self, func_code, address, values):
        refused = await self._gate()
        if refused is not None:
            return refused
        if any(a not in self.registers for a in range(address, address + len(values))):
            return ExcCodes.ILLEGAL_ADDRESS
        for i, value in enumerate(values):
            self.registers[address + i] = value
        print("WRITE", address, *values, flush=True)
        return None


async def main():
    # A request cut off by a close or a stall is expected here, not worth pymodbus's dump.
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--image", required=True, help="JSON file: {addr: [values]}")
    args = parser.parse_args()
    with open(args.image, encoding="utf-8") as file:
        hand = Hand(json.load(file))
    context = ModbusServerContext(devices=hand, single=True)

    async def serve():
        server = ModbusTcpServer(context, address=("127.0.0.1", args.port))
        await server.serve_forever(background=True)
        print("READY", args.port, flush=True)
        return server

    server = await serve()
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader()
    await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
    while True:
        line = (await reader.readline()).decode()
        if not line:
            break
        words = line.split()
        if not words:
            continue
        if words[0] in ("stall", "exception", "ok"):
            hand.mode = words[0]
        elif words[0] == "set":
            addr = int(words[1])
            for i, value in enumerate(words[2:]):
                hand.registers[addr + i] = int(value) & 0xFFFF
        elif words[0] == "close" and server is not None:
            await server.shutdown()
            server = None
            print("CLOSED", flush=True)
        elif words[0] == "reopen" and server is None:
            server = await serve()
        elif words[0] == "quit":
            break
        print("DONE", words[0], flush=True)


if __name__ == "__main__":
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
