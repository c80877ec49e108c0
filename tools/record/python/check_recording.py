#!/usr/bin/env python3
"""Read a bdg recording with the `mcap` package alone: list every channel with its schema,
decode every message (JSON channels with the standard json module, protobuf channels with
mcap-protobuf-support), check each decoded message has the shape its schema promises, and print
the counts as one JSON object on stdout.

    python3 -m venv target/py && target/py/bin/pip install mcap mcap-protobuf-support
    target/py/bin/python tools/record/python/check_recording.py FILE.mcap

Exit 0 when every message decoded, 1 (with the reason on stderr) otherwise.
"""

import json
import sys

from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory


class JsonDecoderFactory(DecoderFactory):
    """JSON messages described by a JSON Schema."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return None
        properties = json.loads(schema.data).get("properties", {})

        def decode(data):
            message = json.loads(data)
            missing = [key for key in properties if key not in message]
            extra = [key for key in message if key not in properties]
            if missing or extra:
                raise ValueError(
                    f"{schema.name}: fields missing {missing}, not in the schema {extra}"
                )
            return message

        return decode


def check_protobuf(schema_name, message):
    """The fields a Foxglove panel needs are there."""
    if schema_name == "foxglove.RawImage":
        bytes_per_pixel = {"rgb8": 3, "16UC1": 2}[message.encoding]
        if len(message.data) != message.step * message.height or message.step != message.width * bytes_per_pixel:
            raise ValueError(f"RawImage {message.width}x{message.height} {message.encoding} has {len(message.data)} bytes")
    elif schema_name == "foxglove.PointCloud":
        if len(message.data) % message.point_stride != 0:
            raise ValueError("PointCloud data is not whole points")
    elif schema_name == "foxglove.FrameTransforms":
        if not message.transforms:
            raise ValueError("FrameTransforms without a transform")


def main():
    if len(sys.argv) != 2:
        print("usage: check_recording.py FILE.mcap", file=sys.stderr)
        return 2
    path = sys.argv[1]
    with open(path, "rb") as stream:
        reader = make_reader(
            stream, decoder_factories=[JsonDecoderFactory(), ProtobufDecoderFactory()]
        )
        summary = reader.get_summary()
        if summary is None:
            print(f"{path}: no summary section", file=sys.stderr)
            return 1
        channels = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            channels[channel.topic] = {
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "message_encoding": channel.message_encoding,
                "count": 0,
            }
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if decoded is None:
                raise ValueError(f"{channel.topic}: message {message.sequence} did not decode")
            if channel.message_encoding == "protobuf":
                check_protobuf(schema.name, decoded)
            channels[channel.topic]["count"] += 1
        metadata = sorted(record.name for record in reader.iter_metadata())
    print(json.dumps({"channels": channels, "metadata": metadata}, sort_keys=True))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as error:  # one line for the Rust test's failure message
        print(f"check_recording.py: {type(error).__name__}: {error}", file=sys.stderr)
        sys.exit(1)
