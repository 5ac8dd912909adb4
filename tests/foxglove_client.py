"""A Foxglove WebSocket client for the tests (protocol `foxglove.sdk.v1`): connects
(retrying until the server listens), subscribes to every channel the server advertises, and
counts the messages per topic until the server closes the connection or the time is up.

    python foxglove_client.py PORT SECONDS

Prints one JSON line: the server's name, the message count per topic, the schema encoding per
topic, and how many time messages came.
"""

import asyncio
import json
import struct
import sys

import websockets

# The foxglove crate 0.30 speaks foxglove.sdk.v1 (and v1.1, whose advertisements differ).
SUBPROTOCOL = "foxglove.sdk.v1"
# Binary opcodes from the server.
MESSAGE_DATA = 0x01
TIME = 0x02


async def main(port: int, seconds: float) -> None:
    uri = f"ws://127.0.0.1:{port}"
    ws = None
    for _ in range(400):
        try:
            ws = await websockets.connect(uri, subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            await asyncio.sleep(0.05)
    if ws is None:
        raise SystemExit(f"no Foxglove server at {uri}")
    topics, counts, encodings = {}, {}, {}
    seen = {"server": None, "time_messages": 0}

    async def read() -> None:
        async for msg in ws:
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "serverInfo":
                    seen["server"] = m.get("name")
                elif m.get("op") == "advertise":
                    subscriptions = []
                    for channel in m["channels"]:
                        sub = len(topics) + 1
                        topics[sub] = channel["topic"]
                        encodings[channel["topic"]] = channel.get("schemaEncoding")
                        subscriptions.append({"id": sub, "channelId": channel["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            elif msg and msg[0] == MESSAGE_DATA:
                (sub,) = struct.unpack_from("<I", msg, 1)
                topic = topics.get(sub, "?")
                counts[topic] = counts.get(topic, 0) + 1
            elif msg and msg[0] == TIME:
                seen["time_messages"] += 1

    try:
        await asyncio.wait_for(read(), seconds)
    except (asyncio.TimeoutError, websockets.ConnectionClosed):
        pass
    print(json.dumps({"server": seen["server"], "topics": counts, "encodings": encodings,
                      "time_messages": seen["time_messages"]}))


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), float(sys.argv[2])))
