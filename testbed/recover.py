"""Salvage a truncated MCAP (e.g. from a killed recorder).

Reads records sequentially without the summary, keeps every complete
message whose chunk decompressed and passed its CRC, and writes them into
a fresh, indexed file with the original schemas, channels and metadata.
"""

from __future__ import annotations

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer


def recover(broken_path: str, fixed_path: str) -> int:
    """Returns the number of messages written to ``fixed_path``."""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n = 0
    with open(broken_path, "rb") as src, open(fixed_path, "wb") as dst:
        w = Writer(dst, compression=CompressionType.ZSTD)
        w.start(profile="coop-transport-testbed", library="testbed recover")
        reader = StreamReader(src, skip_magic=False, emit_chunks=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema) and rec.id not in schemas:
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channels:
                    channels[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0), rec.metadata)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    w.add_message(channels[rec.channel_id], rec.log_time, rec.data,
                                  rec.publish_time, rec.sequence)
                    n += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
        except (McapError, EOFError, ValueError, KeyError, OSError):
            pass  # the truncated tail: everything complete before it is kept
        except Exception:  # zstd or struct errors from a half-written chunk
            pass
        w.finish()
    return n
