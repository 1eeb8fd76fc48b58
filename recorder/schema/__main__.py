"""Print the schema as .proto text: ``python -m recorder.schema > recorder/schema/explog.proto``."""

from recorder.schema import proto_source

print(proto_source(), end="")
