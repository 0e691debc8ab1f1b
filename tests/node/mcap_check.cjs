// Reads an MCAP file made by `spine log export --mcap` with the TypeScript reader
// @mcap/core (zstd through @foxglove/wasm-zstd) and validates it: the summary CRC and
// index (McapIndexedReader), every chunk's CRC (readMessages with validateCrcs, and a
// McapStreamReader pass), the data section CRC, statistics against what was read, and
// per-topic counts through the message indexes. Prints one JSON line of per-topic counts.
// Usage: node tests/node/mcap_check.cjs FILE.mcap   (NODE_PATH: target/npm-mcap/node_modules)
"use strict";
const fs = require("fs");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const zstd = require("@foxglove/wasm-zstd");
const { crc32 } = require("@foxglove/crc");

function fail(msg) {
  console.error(`mcap_check.cjs: ${msg}`);
  process.exit(1);
}

async function main() {
  const path = process.argv[2];
  if (!path) fail("usage: mcap_check.cjs FILE.mcap");
  const bytes = fs.readFileSync(path);
  await zstd.isLoaded;
  const decompressHandlers = {
    zstd: (buffer, decompressedSize) => zstd.decompress(buffer, Number(decompressedSize)),
  };
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  // Initialize reads the footer and summary and checks the summary CRC
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  if (reader.chunkIndexes.length === 0) fail("no chunk indexes in the summary");
  for (const ci of reader.chunkIndexes) {
    if (ci.compression !== "zstd") fail(`chunk at ${ci.chunkStartOffset}: compression ${ci.compression}`);
    if (ci.messageIndexOffsets.size === 0) fail(`chunk at ${ci.chunkStartOffset}: no message indexes`);
  }
  if (reader.footer.summaryCrc === 0) fail("no summary CRC");
  // the data section CRC: every byte before the DataEnd record
  if (reader.dataSectionCrc === undefined) fail("no data section CRC");
  const dataCrc = crc32(bytes.subarray(0, Number(reader.dataEndOffset)));
  if (dataCrc !== reader.dataSectionCrc) fail(`data section CRC ${dataCrc} != ${reader.dataSectionCrc}`);
  // every message through the index, chunk CRCs checked
  const counts = {};
  let n = 0;
  let last = -1n;
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    const ch = reader.channelsById.get(m.channelId);
    if (!ch) fail(`message on unknown channel ${m.channelId}`);
    if (m.logTime < last) fail("indexed read is not in log-time order");
    last = m.logTime;
    counts[ch.topic] = (counts[ch.topic] ?? 0) + 1;
    n++;
  }
  const stats = reader.statistics;
  if (!stats) fail("no statistics record");
  if (stats.messageCount !== BigInt(n)) fail(`statistics say ${stats.messageCount} messages, read ${n}`);
  if (stats.channelCount !== reader.channelsById.size) fail("statistics channel count");
  // per topic through the message indexes (a topic-filtered read)
  for (const [topic, count] of Object.entries(counts)) {
    let k = 0;
    for await (const _m of reader.readMessages({ topics: [topic] })) k++;
    if (k !== count) fail(`${topic}: ${k} messages by topic, ${count} in the full read`);
  }
  // a linear pass with the stream reader, chunk CRCs checked
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  let streamed = 0;
  let sawFooter = false;
  for (let rec; (rec = stream.nextRecord()); ) {
    if (rec.type === "Message") streamed++;
    if (rec.type === "Footer") sawFooter = true;
  }
  if (!stream.done() || !sawFooter) fail("stream reader did not reach the footer");
  if (streamed !== n) fail(`stream reader read ${streamed} messages, indexed ${n}`);
  const metadata = [];
  for await (const md of reader.readMetadata()) metadata.push(md.name);
  console.log(JSON.stringify({ messages: n, chunks: reader.chunkIndexes.length, counts, metadata }));
}

main().catch((e) => fail(e && e.stack ? e.stack : String(e)));
