#!/usr/bin/env python3
"""A TCP proxy that delays and rate-limits both directions: the stand-in for `tc netem`
on kernels without sch_netem (scripts/netns-farm.sh uses it there).

    shape-proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS MBIT
"""
import asyncio
import sys
import time


async def pipe(reader, writer, delay, rate):
    # Each chunk leaves `delay` after it arrived, and no sooner than the link's rate
    # allows after the previous one (a token bucket of one chunk).
    free_at = 0.0
    queue = asyncio.Queue()

    async def sender():
        nonlocal free_at
        while True:
            item = await queue.get()
            if item is None:
                break
            arrived, data = item
            now = time.monotonic()
            start = max(arrived + delay, free_at, now)
            free_at = start + len(data) * 8 / rate
            await asyncio.sleep(max(0.0, free_at - now))
            writer.write(data)
            await writer.drain()
        writer.close()

    task = asyncio.create_task(sender())
    try:
        while True:
            data = await reader.read(64 * 1024)
            if not data:
                break
            await queue.put((time.monotonic(), data))
    finally:
        await queue.put(None)
        await task


async def main():
    lhost, lport = sys.argv[1].rsplit(":", 1)
    thost, tport = sys.argv[2].rsplit(":", 1)
    delay = float(sys.argv[3]) / 1000.0
    rate = float(sys.argv[4]) * 1e6

    async def handle(cr, cw):
        sr, sw = await asyncio.open_connection(thost, int(tport))
        await asyncio.gather(pipe(cr, sw, delay, rate), pipe(sr, cw, delay, rate),
                             return_exceptions=True)

    server = await asyncio.start_server(handle, lhost, int(lport))
    print("listening", flush=True)
    async with server:
        await server.serve_forever()


asyncio.run(main())
