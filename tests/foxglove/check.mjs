// Foxglove's own reading of omnifuzz's data: every channel's JSON schema through the
// parser Foxglove Studio runs on it (`parseJsonSchema`, taken from the published
// @foxglove/studio-base bundle, not rewritten), and every `foxglove.*` message checked
// against the official schema of @foxglove/schemas.
//
//   node check.mjs mcap FILE          a recorded run (run.mcap)
//   node check.mjs live URL SECONDS   `omnifuzz view`'s stream, read for SECONDS
//
// Prints one JSON report on stdout; exits 1 when any check fails, 2 on a usage error.
// Driven by the integration tests (tests/foxglove_checks.rs); runnable by hand.

import { readFileSync } from "node:fs";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);

/// Studio's parser, out of the bundle it ships in: the function between its module's
/// marker and the next one, evaluated with the one library it uses (base64, for `bytes`).
export function foxgloveParser() {
  const bundle = readFileSync(require.resolve("@foxglove/studio-base/assets/index.js"), "utf8");
  const marker = "CONCATENATED MODULE: ../mcap-support/src/parseJsonSchema.ts";
  const at = bundle.indexOf(marker);
  if (at < 0) throw new Error("parseJsonSchema not found in @foxglove/studio-base");
  const start = bundle.indexOf("function parseJsonSchema(", at);
  const end = bundle.indexOf("\n// EXTERNAL MODULE", start);
  const text = bundle.slice(start, end);
  // eslint-disable-next-line no-new-func
  return new Function("base64", `${text}\nreturn parseJsonSchema;`)(require("@protobufjs/base64"));
}

/// The official JSON schemas, by Foxglove's schema name (`foxglove.PoseInFrame`).
function officialValidators() {
  const Ajv = require("ajv");
  const ajv = new Ajv({ strict: false, allErrors: false });
  const schemas = require("@foxglove/schemas/jsonschema");
  const byName = new Map();
  for (const s of Object.values(schemas)) {
    if (s && typeof s.title === "string") byName.set(s.title, { schema: s, validate: ajv.compile(s) });
  }
  return byName;
}

class Report {
  constructor() {
    this.parse = foxgloveParser();
    this.official = officialValidators();
    this.channels = new Map(); // id → {topic, schemaName, datatypes, error, messages, invalid}
    this.failures = [];
  }

  channel(id, topic, schemaName, encoding, schemaEncoding, schemaText) {
    const c = { topic, schemaName, encoding, schemaEncoding, datatypes: 0, messages: 0, invalid: 0 };
    this.channels.set(id, c);
    if (schemaEncoding !== "jsonschema" || encoding !== "json") {
      this.fail(`${topic}: encoding ${encoding}/${schemaEncoding}, not json/jsonschema`);
      return;
    }
    try {
      const schema = JSON.parse(schemaText);
      const { datatypes } = this.parse(schema, schemaName);
      c.datatypes = datatypes.size;
      const official = this.official.get(schemaName);
      if (schemaName.startsWith("foxglove.")) {
        if (!official) this.fail(`${topic}: ${schemaName} is no schema of @foxglove/schemas`);
        else if (JSON.stringify(official.schema) !== JSON.stringify(schema)) {
          this.fail(`${topic}: the ${schemaName} schema is not the official text of @foxglove/schemas`);
        }
      }
    } catch (e) {
      c.error = String(e.message ?? e);
      this.fail(`${topic} (${schemaName}): Foxglove's parser refuses its schema: ${c.error}`);
    }
  }

  message(id, logTimeNs, bytes) {
    const c = this.channels.get(id);
    if (!c) {
      this.fail(`a message on channel ${id}, which was never announced`);
      return;
    }
    c.messages += 1;
    c.firstNs ??= logTimeNs;
    c.lastNs = logTimeNs;
    let value;
    try {
      value = JSON.parse(Buffer.from(bytes).toString("utf8"));
    } catch (e) {
      c.invalid += 1;
      if (c.invalid === 1) this.fail(`${c.topic}: a message is not JSON: ${e.message}`);
      return;
    }
    const official = this.official.get(c.schemaName);
    if (official && !official.validate(value)) {
      c.invalid += 1;
      if (c.invalid === 1) {
        this.fail(`${c.topic}: a message fails ${c.schemaName}: ${JSON.stringify(official.validate.errors)}`);
      }
    }
    return value;
  }

  fail(what) {
    this.failures.push(what);
  }

  finish(extra) {
    for (const c of this.channels.values()) {
      if (c.messages === 0) this.fail(`${c.topic}: no message`);
    }
    const out = { ok: this.failures.length === 0, failures: this.failures, ...extra };
    out.channels = [...this.channels.values()];
    console.log(JSON.stringify(out, (k, v) => (typeof v === "bigint" ? Number(v) : v), 1));
    process.exit(out.ok ? 0 : 1);
  }
}

async function checkMcap(path) {
  const { McapStreamReader } = require("@mcap/core");
  const fzstd = require("fzstd");
  const r = new Report();
  const reader = new McapStreamReader({
    validateCrcs: true,
    decompressHandlers: { zstd: (data, size) => fzstd.decompress(data, new Uint8Array(Number(size))) },
  });
  reader.append(readFileSync(path));
  const schemas = new Map();
  const metadata = [];
  const attachments = [];
  let last = -1n;
  let backwards = 0;
  let firstNs;
  for (let rec; (rec = reader.nextRecord()); ) {
    switch (rec.type) {
      case "Schema":
        schemas.set(rec.id, rec);
        break;
      case "Channel": {
        // The summary section repeats every channel: the first record is the one.
        if (r.channels.has(rec.id)) break;
        const s = schemas.get(rec.schemaId);
        r.channel(rec.id, rec.topic, s?.name ?? "", rec.messageEncoding, s?.encoding ?? "", new TextDecoder().decode(s?.data ?? new Uint8Array()));
        break;
      }
      case "Message":
        if (rec.logTime < last) backwards += 1;
        last = rec.logTime > last ? rec.logTime : last;
        firstNs ??= rec.logTime;
        r.message(rec.channelId, rec.logTime, rec.data);
        break;
      case "Metadata":
        metadata.push({ name: rec.name, keys: [...rec.metadata.keys()] });
        break;
      case "Attachment":
        attachments.push({ name: rec.name, mediaType: rec.mediaType, bytes: rec.data.byteLength });
        break;
      default:
    }
  }
  if (!reader.done()) r.fail("the file ends inside a record");
  if (backwards > 0) r.fail(`${backwards} messages go back in log time (chunks out of time order)`);
  // Log time is wall-clock: a timeline that starts in 1970 means it is not.
  const year = firstNs === undefined ? 0 : new Date(Number(firstNs / 1000000n)).getUTCFullYear();
  if (year < 2020) r.fail(`log time starts in ${year}: not the run's wall-clock time`);
  r.finish({ source: path, metadata, attachments, firstYear: year });
}

async function checkLive(url, seconds) {
  const { WebSocket } = await import("ws");
  const r = new Report();
  const ws = new WebSocket(url, ["foxglove.websocket.v1"]);
  let serverInfo;
  let times = 0;
  let lastTime = 0n;
  let maxSkew = 0n; // the largest gap between a message's stamp and the stream's time, ns
  const subs = new Map(); // subscription id → channel id
  const jumps = []; // timestamps of poses a metre or more from the last
  let lastPose;
  ws.binaryType = "nodebuffer";
  ws.on("message", (data, isBinary) => {
    if (!isBinary) {
      const m = JSON.parse(data.toString());
      if (m.op === "serverInfo") serverInfo = m;
      if (m.op === "advertise") {
        const subscriptions = [];
        for (const c of m.channels) {
          r.channel(c.id, c.topic, c.schemaName, c.encoding, c.schemaEncoding, c.schema);
          subs.set(c.id, c.id);
          subscriptions.push({ id: c.id, channelId: c.id });
        }
        ws.send(JSON.stringify({ op: "subscribe", subscriptions }));
      }
      return;
    }
    const buf = data;
    if (buf[0] === 1) {
      const sub = buf.readUInt32LE(1);
      const ts = buf.readBigUInt64LE(5);
      const ch = subs.get(sub);
      if (lastTime > 0n) {
        const d = ts > lastTime ? ts - lastTime : lastTime - ts;
        if (d > maxSkew) maxSkew = d;
      }
      const value = r.message(ch, ts, buf.subarray(13));
      const c = r.channels.get(ch);
      if (c && ts === 0n) {
        c.zeroStamps = (c.zeroStamps ?? 0) + 1;
      }
      // The robot drives at most a few m/s: a pose a metre from the last is a jump (the
      // end of a run once showed as a pose at the origin).
      const p = c?.topic === "/robot/pose" ? value?.pose?.position : undefined;
      if (p) {
        if (lastPose && Math.hypot(p.x - lastPose.x, p.y - lastPose.y) > 1.0) jumps.push(ts);
        lastPose = p;
      }
    } else if (buf[0] === 2) {
      times += 1;
      lastTime = buf.readBigUInt64LE(1);
    }
  });
  ws.on("error", (e) => {
    r.fail(`websocket: ${e.message}`);
    r.finish({ source: url });
  });
  await new Promise((resolve) => setTimeout(resolve, seconds * 1000));
  ws.close();
  if (!serverInfo) r.fail("no serverInfo");
  else if (!serverInfo.capabilities?.includes("time")) r.fail("serverInfo offers no time capability");
  if (times === 0) r.fail("no time message");
  for (const c of r.channels.values()) {
    if (c.zeroStamps) r.fail(`${c.topic}: ${c.zeroStamps} messages with timestamp 0`);
  }
  if (jumps.length) r.fail(`the robot's pose jumps a metre or more ${jumps.length} times`);
  // A message stamped far from the stream's time lands off Foxglove's timeline (it warns
  // "receiveTime very different from player.currentTime" and the 3D panel shows nothing).
  if (maxSkew > 1_000_000_000n) r.fail(`a message is stamped ${Number(maxSkew) / 1e9} s from the stream's time`);
  r.finish({ source: url, serverInfo, times, lastTime, maxSkewNs: maxSkew });
}

const [mode, arg, secs] = process.argv.slice(2);
if (mode === "mcap" && arg) await checkMcap(arg);
else if (mode === "live" && arg) await checkLive(arg, Number(secs ?? 5));
else {
  console.error("usage: node check.mjs mcap FILE | live URL [SECONDS]");
  process.exit(2);
}
