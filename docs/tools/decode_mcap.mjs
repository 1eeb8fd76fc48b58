// Check that Foxglove can read a log: decode every message with the TypeScript MCAP reader
// Foxglove uses. Set-up: npm install @mcap/core protobufjs fzstd; run: node decode_mcap.mjs LOG
// (prints each channel with its schema, encoding and message count, and the failures).
// Decode every message of an MCAP file the way Foxglove does: @mcap/core's indexed reader,
// protobuf messages through protobufjs from the channel's FileDescriptorSet, JSON parsed.
import { McapIndexedReader } from "@mcap/core";
import { open } from "node:fs/promises";
import * as fzstd from "fzstd";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const path = process.argv[2];
const fh = await open(path, "r");
const size = (await fh.stat()).size;
const readable = {
  size: async () => BigInt(size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (buf, n) => fzstd.decompress(buf, new Uint8Array(Number(n))) },
});
const decoders = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  if (ch.messageEncoding === "protobuf") {
    const fds = descriptor.FileDescriptorSet.decode(schema.data);
    const root = protobuf.Root.fromDescriptor(fds);
    const type = root.lookupType(schema.name);
    decoders.set(id, (d) => type.toObject(type.decode(d)));
  } else if (ch.messageEncoding === "json") {
    decoders.set(id, (d) => JSON.parse(new TextDecoder().decode(d)));
  } else {
    decoders.set(id, null);
  }
}
const counts = new Map();
let failed = 0;
for await (const msg of reader.readMessages()) {
  const ch = reader.channelsById.get(msg.channelId);
  const dec = decoders.get(msg.channelId);
  try {
    if (dec) dec(msg.data);
    counts.set(ch.topic, (counts.get(ch.topic) ?? 0) + 1);
  } catch (e) {
    failed++;
    if (failed < 5) console.log("FAIL", ch.topic, e.message);
  }
}
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  console.log(`${ch.topic}\t${schema?.name}\t${ch.messageEncoding}\t${counts.get(ch.topic) ?? 0}`);
}
console.log(`decoded ${[...counts.values()].reduce((a, b) => a + b, 0)} messages, ${failed} failed`);
await fh.close();
