// Reads a vfc MCAP log with the official TypeScript reader (@mcap/core), as Foxglove-style viewers do:
// every channel's messages, JSON schemas parsed and messages JSON.parse'd, the raw-frame protobuf schema
// loaded with protobufjs and every protobuf message decoded (raw frames and the official foxglove.* schemas),
// log-time order checked; the raw frames hashed in arrival (publishTime) order. Prints one JSON summary line.
import { open } from "node:fs/promises";
import { createHash } from "node:crypto";
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const path = process.argv[2];
const fh = await open(path, "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
const decoders = new Map();
for (const [id, schema] of reader.schemasById) {
  if (schema.encoding === "jsonschema") {
    JSON.parse(new TextDecoder().decode(schema.data));
  } else if (schema.encoding === "protobuf") {
    const set = descriptor.FileDescriptorSet.decode(schema.data);
    const root = protobuf.Root.fromDescriptor(set);
    decoders.set(id, root.lookupType(schema.name));
  } else {
    throw new Error(`unexpected schema encoding ${schema.encoding}`);
  }
}
const counts = {};
const rawFrames = { rx: [], tx: [] };
const decodedTypes = {};
let last = -1n, total = 0, outOfOrder = 0;
for await (const msg of reader.readMessages()) {
  const ch = reader.channelsById.get(msg.channelId);
  if (msg.logTime < last) outOfOrder++;
  last = msg.logTime;
  if (ch.messageEncoding === "json") {
    JSON.parse(new TextDecoder().decode(msg.data));
  } else {
    const decoded = decoders.get(ch.schemaId).decode(msg.data);
    const name = reader.schemasById.get(ch.schemaId).name;
    decodedTypes[name] = (decodedTypes[name] ?? 0) + 1;
    if (ch.topic === "/mavlink/rx") rawFrames.rx.push([msg.publishTime, rawFrames.rx.length, decoded.frame]);
    if (ch.topic === "/mavlink/tx") rawFrames.tx.push([msg.publishTime, rawFrames.tx.length, decoded.frame]);
  }
  counts[ch.topic] = (counts[ch.topic] ?? 0) + 1;
  total++;
}
const hash = (frames) => {
  frames.sort((a, b) => (a[0] < b[0] ? -1 : a[0] > b[0] ? 1 : a[1] - b[1]));
  const h = createHash("sha256");
  for (const f of frames) h.update(f[2]);
  return h.digest("hex");
};
const metadata = [];
for await (const m of reader.readMetadata()) metadata.push(m.name);
const attachments = [];
for await (const a of reader.readAttachments()) attachments.push(a.name);
console.log(JSON.stringify({
  total, outOfOrder, counts, metadata, attachments, decodedTypes,
  schemas: [...reader.schemasById.values()].map((s) => s.name),
  sha256: { rx: hash(rawFrames.rx), tx: hash(rawFrames.tx) },
}));
await fh.close();
