"""Independent check of a Rivals recording with the reference `mcap` Python package:
prints {"topic": message_count, ...} as JSON, plus the schema names and encodings."""
import json
import sys

from mcap.reader import make_reader


def main(path):
    counts = {}
    schemas = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = [schema.name if schema else "", schema.encoding if schema else "", channel.message_encoding]
    print(json.dumps({"counts": counts, "schemas": schemas, "has_summary": summary is not None}))


if __name__ == "__main__":
    main(sys.argv[1])
