// Independent reader for tests/test_mcap_node.py: reads a forcetune MCAP log with
// @mcap/core's McapIndexedReader (the TypeScript implementation Foxglove uses), decodes
// the protobuf messages with protobufjs from the schema's FileDescriptorSet (no generated
// code), and prints what it found as JSON on stdout.
//
// usage: node read_mcap.cjs NODE_PREFIX LOG.mcap
"use strict";

const fs = require("fs");
const path = require("path");
const { createRequire } = require("module");

const [prefix, file] = process.argv.slice(2);
const requireFrom = createRequire(path.join(path.resolve(prefix), "package.json"));
const { McapIndexedReader } = requireFrom("@mcap/core");
const protobuf = requireFrom("protobufjs");
const descriptor = requireFrom("protobufjs/ext/descriptor");
const fzstd = requireFrom("fzstd");

// IReadable over a file descriptor (random access, as the indexed reader needs).
class FileReadable {
  constructor(fd) {
    this.fd = fd;
    this.length = fs.fstatSync(fd).size;
  }
  async size() {
    return BigInt(this.length);
  }
  async read(offset, size) {
    const buf = Buffer.alloc(Number(size));
    const n = fs.readSync(this.fd, buf, 0, buf.length, Number(offset));
    if (n !== buf.length) throw new Error(`short read at ${offset}`);
    return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
  }
}

async function main() {
  const fd = fs.openSync(file, "r");
  const reader = await McapIndexedReader.Initialize({
    readable: new FileReadable(fd),
    decompressHandlers: {
      zstd: (buffer, decompressedSize) =>
        fzstd.decompress(buffer, new Uint8Array(Number(decompressedSize))),
    },
  });

  const types = new Map(); // schema id -> protobufjs Type
  for (const [id, schema] of reader.schemasById) {
    if (schema.encoding === "protobuf") {
      const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(schema.data));
      types.set(id, root.lookupType(schema.name));
    }
  }

  const channels = {};
  const events = [];
  const text = new TextDecoder();
  for await (const msg of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(msg.channelId);
    const schema = reader.schemasById.get(channel.schemaId);
    if (channel.messageEncoding === "json") {
      events.push({ log_time: msg.logTime.toString(), event: JSON.parse(text.decode(msg.data)) });
      continue;
    }
    const type = types.get(channel.schemaId);
    const block = type.toObject(type.decode(msg.data), { longs: String, defaults: true });
    const c = (channels[channel.topic] ??= {
      schema: schema.name,
      schema_encoding: schema.encoding,
      message_encoding: channel.messageEncoding,
      metadata: Object.fromEntries(channel.metadata),
      blocks: [],
      values: [],
    });
    c.blocks.push({
      log_time: msg.logTime.toString(),
      publish_time: msg.publishTime.toString(),
      start_time_ns: block.startTimeNs,
      sample_rate_hz: block.sampleRateHz,
      unit: block.unit,
      n: block.values.length,
    });
    for (const v of block.values) c.values.push(v);
  }

  const metadata = [];
  for await (const m of reader.readMetadata()) {
    metadata.push({ name: m.name, metadata: Object.fromEntries(m.metadata) });
  }
  const attachments = [];
  for await (const a of reader.readAttachments({ validateCrcs: true })) {
    attachments.push({
      name: a.name,
      media_type: a.mediaType ?? a.contentType,
      data: Buffer.from(a.data).toString("base64"),
    });
  }
  const stats = reader.statistics;
  process.stdout.write(
    JSON.stringify({
      library: reader.header.library,
      chunks: reader.chunkIndexes.map((c) => c.compression),
      message_count: stats ? stats.messageCount.toString() : null,
      channels,
      events,
      metadata,
      attachments,
    }),
  );
  fs.closeSync(fd);
}

main().catch((err) => {
  process.stderr.write(`${err.stack || err}\n`);
  process.exit(1);
});
