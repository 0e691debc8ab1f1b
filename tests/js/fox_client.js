// A Foxglove WebSocket client for the bridge's integration tests (tests/it/foxglove.rs),
// built on @foxglove/ws-protocol's FoxgloveClient. The Rust test compares what it
// writes with the stack's own log; this script only connects and records.
//
// SECONDS count from the moment the connection opens (node's own start-up and the
// handshake take up to a second on a loaded 2-core host); no connection within 30 s is
// an error.
//
//   node fox_client.js record URL OUT.json SECONDS TOPIC...   subscribe to TOPICs, record
//   node fox_client.js hostile URL OUT.json SECONDS TOPIC     garbage frames, unknown ids,
//                                                             then drop mid-stream
//   node fox_client.js publish URL OUT.json SECONDS TOPIC SCHEMA JSON
//                                                             advertise TOPIC and send JSON
//
// NODE_PATH must reach @foxglove/ws-protocol and ws (the test installs them).
"use strict";

const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [mode, url, out, secondsArg, ...rest] = process.argv.slice(2);
const seconds = Number(secondsArg);
if (!mode || !url || !out || !(seconds > 0)) {
  console.error("usage: fox_client.js record|hostile|publish URL OUT.json SECONDS ...");
  process.exit(2);
}

const result = {
  mode,
  server: null,
  advertised: [],
  statuses: [],
  errors: [],
  messages: {},
  closed: false,
};
const decoder = new TextDecoder();

function finish(code) {
  fs.writeFileSync(out, JSON.stringify(result));
  process.exit(code);
}

// The Foxglove SDK's server speaks the ws-protocol under the name foxglove.sdk.v1 (and
// answers 400 to a client that offers only foxglove.websocket.v1, FoxgloveClient's name).
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

function connect() {
  const ws = new WebSocket(url, SUBPROTOCOLS);
  const client = new FoxgloveClient({ ws });
  client.on("serverInfo", (info) => {
    result.server = { name: info.name, capabilities: info.capabilities };
  });
  client.on("status", (s) => result.statuses.push({ level: s.level, message: s.message }));
  client.on("error", (e) => result.errors.push(String(e && e.message ? e.message : e)));
  client.on("close", () => {
    result.closed = true;
  });
  return { ws, client };
}

const OPEN_WITHIN_MS = 30000;

// Runs `done` SECONDS after `ws` opens; gives up (exit 1) if it does not open in time.
function afterOpen(ws, done) {
  const giveUp = setTimeout(() => {
    result.errors.push(`no connection within ${OPEN_WITHIN_MS} ms`);
    console.error(`fox_client.js: no connection to ${url} within ${OPEN_WITHIN_MS} ms`);
    finish(1);
  }, OPEN_WITHIN_MS);
  ws.on("open", () => {
    clearTimeout(giveUp);
    setTimeout(done, seconds * 1000);
  });
}

// Subscribes to each of `topics` as soon as it is advertised; records its messages.
function recordTopics(client, topics) {
  const bySub = new Map();
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      result.advertised.push({
        id: ch.id,
        topic: ch.topic,
        encoding: ch.encoding,
        schemaName: ch.schemaName,
        schemaEncoding: ch.schemaEncoding,
        schema: ch.schema,
      });
      if (topics.includes(ch.topic) && ![...bySub.values()].includes(ch.topic)) {
        bySub.set(client.subscribe(ch.id), ch.topic);
        result.messages[ch.topic] = [];
      }
    }
  });
  client.on("message", (m) => {
    const topic = bySub.get(m.subscriptionId);
    if (topic === undefined) {
      result.errors.push(`message for unknown subscription ${m.subscriptionId}`);
      return;
    }
    const bytes = new Uint8Array(m.data.buffer, m.data.byteOffset, m.data.byteLength);
    let data;
    try {
      data = JSON.parse(decoder.decode(bytes));
    } catch (e) {
      result.errors.push(`${topic}: not JSON: ${e.message}`);
      return;
    }
    result.messages[topic].push({ t_ns: m.timestamp.toString(), data });
  });
}

function record(topics) {
  const { ws, client } = connect();
  recordTopics(client, topics);
  afterOpen(ws, () => {
    client.close();
    finish(0);
  });
}

// Sends what no client should: text that is not JSON, JSON ops that do not exist,
// binary frames of unknown opcodes, subscriptions to channel ids never advertised and
// unsubscriptions of ids never used; then subscribes to TOPIC and drops the connection
// while messages stream, without a close handshake.
function hostile(topic) {
  const { ws, client } = connect();
  recordTopics(client, [topic]);
  ws.on("open", () => {
    ws.send("this is not JSON {{{");
    ws.send(JSON.stringify({ op: "noSuchOp", x: 1 }));
    ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: 1, channelId: 987654 }] }));
    ws.send(JSON.stringify({ op: "subscribe", subscriptions: "nope" }));
    ws.send(JSON.stringify({ op: "unsubscribe", subscriptionIds: [424242] }));
    ws.send(Buffer.from([0xff, 1, 2, 3, 4, 5]));
    ws.send(Buffer.from([0x01]));
    ws.send(Buffer.alloc(70000, 0xab));
  });
  afterOpen(ws, () => {
    const n = (result.messages[topic] || []).length;
    result.before_drop = n;
    ws.terminate();
    finish(0);
  });
}

function publish(topic, schemaName, body) {
  const { ws, client } = connect();
  ws.on("open", () => {
    setTimeout(() => {
      try {
        const id = client.advertise({ topic, encoding: "json", schemaName });
        client.sendMessage(id, new TextEncoder().encode(body));
        result.sent = true;
      } catch (e) {
        result.errors.push(`publish: ${e.message}`);
      }
    }, 200);
  });
  afterOpen(ws, () => {
    client.close();
    finish(0);
  });
}

if (mode === "record") {
  record(rest);
} else if (mode === "hostile") {
  hostile(rest[0]);
} else if (mode === "publish") {
  publish(rest[0], rest[1], rest[2]);
} else {
  console.error(`unknown mode ${mode}`);
  process.exit(2);
}
