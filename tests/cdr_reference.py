"""The reference CDR bytes for tests: what mcap-ros2-support's public Writer writes for a message
(an MCAP in memory, read back raw with mcap's reader), to hold the project's own encoders to."""
import io

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer


def reference_cdr(schema_name: str, msgdef: str, msgs: list) -> list[bytes]:
    """The CDR payload of each of ``msgs`` (dicts in the schema) as mcap_ros2.writer.Writer encodes it."""
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.NONE)
    schema = w.register_msgdef(schema_name, msgdef)
    for k, m in enumerate(msgs):
        w.write_message("/t", schema, m, log_time=k, publish_time=k, sequence=k)
    w.finish()
    buf.seek(0)
    return [bytes(m.data) for _, _, m in make_reader(buf).iter_messages()]
