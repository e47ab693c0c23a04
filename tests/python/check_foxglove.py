"""Checks a `rivals log export --format foxglove` file with the reference `mcap` package: every
channel is JSON with a JSON Schema, camera frames are foxglove.RawImage whose data holds
width x height x 3 bytes, and times are wall-clock epoch nanoseconds of today (not 1970).
Prints {"topic": count}."""
import base64
import json
import sys
import time

from mcap.reader import make_reader


def main(path):
    counts = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert channel.message_encoding == "json", channel.topic
            assert schema.encoding == "jsonschema", channel.topic
            body = json.loads(message.data)
            now = time.time()
            for t in (message.log_time, message.publish_time):
                assert now - 86400 < t / 1e9 < now + 86400, (channel.topic, t)
            if schema.name == "foxglove.RawImage":
                assert now - 86400 < body["timestamp"]["sec"] < now + 86400, body["timestamp"]
                assert body["encoding"] == "rgb8"
                assert len(base64.b64decode(body["data"])) == body["width"] * body["height"] * 3
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    print(json.dumps(counts))


if __name__ == "__main__":
    main(sys.argv[1])
