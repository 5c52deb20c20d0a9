#!/usr/bin/env node
// Opens one of our 3DGS point_cloud.ply files in an independent third-party tool,
// PlayCanvas' splat-transform (installed by scripts/setup_node_tools.sh), converts it
// to CSV and checks what the tool read against what we wrote: the Gaussian count,
// the first and last positions, the positions' bounding box, and the number of SH
// rest coefficients. Exits 0 and prints "ok: ..." when everything matches, 1 with a
// message naming each mismatch otherwise, 2 on bad arguments (or a --tool that does
// not exist), 77 when no tool is given and none is installed (a CTest skip).
//
// usage: node third_party_ply_check.mjs --ply FILE [--info model_info.json]
//          [--count N] [--first x,y,z] [--last x,y,z] [--min x,y,z] [--max x,y,z]
//          [--sh-degree D] [--tol 1e-6] [--tool PATH]
// --info reads the expectations written by ipg-make-model; explicit flags override
// them. The tool is --tool, else $IPG_SPLAT_TRANSFORM, else the path recorded in
// ${IPG_CACHE_DIR:-/var/cache/ipg-sim}/node-tools-current by the setup script.
//
// splat-transform 2.x reads only binary_little_endian bodies (it misreads big-endian
// and ASCII files without complaint), so other encodings are refused here.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import readline from 'node:readline';

const USAGE =
  'usage: node third_party_ply_check.mjs --ply FILE [--info model_info.json] [--count N]\n' +
  '         [--first x,y,z] [--last x,y,z] [--min x,y,z] [--max x,y,z] [--sh-degree D]\n' +
  '         [--tol 1e-6] [--tool PATH]\n';

function usageError(message) {
  process.stderr.write(`third_party_ply_check: ${message}\n${USAGE}`);
  process.exit(2);
}

// Exit code 77 (CTest's SKIP_RETURN_CODE): the tool was not found where the setup
// script records it, so nothing could be checked.
function skip(message) {
  process.stdout.write(`SKIP: ${message}\n`);
  process.exit(77);
}

function parseVector(flag, text) {
  const parts = String(text).split(',').map((s) => Number(s.trim()));
  if (parts.length !== 3 || parts.some((v) => !Number.isFinite(v))) usageError(`${flag}: expected x,y,z, got '${text}'`);
  return parts;
}

function parseArgs(argv) {
  const opts = {};
  const known = new Set(['--ply', '--info', '--count', '--first', '--last', '--min', '--max', '--sh-degree', '--tol', '--tool']);
  for (let i = 0; i < argv.length; i += 2) {
    const flag = argv[i];
    if (flag === '-h' || flag === '--help') {
      process.stdout.write(USAGE);
      process.exit(0);
    }
    if (!known.has(flag)) usageError(`unknown option '${flag}'`);
    if (i + 1 >= argv.length) usageError(`option '${flag}' needs a value`);
    opts[flag.slice(2)] = argv[i + 1];
  }
  if (!opts.ply) usageError('--ply is required');
  return opts;
}

function expectations(opts) {
  const expect = {};
  if (opts.info) {
    let info;
    try {
      info = JSON.parse(fs.readFileSync(opts.info, 'utf8'));
    } catch (e) {
      usageError(`--info: cannot read '${opts.info}': ${e.message}`);
    }
    for (const key of ['count', 'sh_degree']) if (info[key] !== undefined) expect[key] = Number(info[key]);
    for (const key of ['first', 'last', 'min', 'max']) if (info[key] !== undefined) expect[key] = parseVector(`--info ${key}`, info[key].join(','));
  }
  if (opts.count !== undefined) {
    if (!/^[0-9]+$/.test(opts.count)) usageError(`--count: expected a non-negative integer, got '${opts.count}'`);
    expect.count = Number(opts.count);
  }
  if (opts['sh-degree'] !== undefined) {
    if (!/^[0-3]$/.test(opts['sh-degree'])) usageError(`--sh-degree: expected 0..3, got '${opts['sh-degree']}'`);
    expect.sh_degree = Number(opts['sh-degree']);
  }
  for (const key of ['first', 'last', 'min', 'max']) if (opts[key] !== undefined) expect[key] = parseVector(`--${key}`, opts[key]);
  if (expect.count === undefined) usageError('no expected count (give --count or --info)');
  expect.tol = opts.tol !== undefined ? Number(opts.tol) : 1e-6;
  if (!(expect.tol >= 0)) usageError(`--tol: expected a non-negative number, got '${opts.tol}'`);
  return expect;
}

function findTool(opts) {
  let tool = opts.tool || process.env.IPG_SPLAT_TRANSFORM;
  if (!tool) {
    const record = path.join(process.env.IPG_CACHE_DIR || '/var/cache/ipg-sim', 'node-tools-current');
    if (!fs.existsSync(record)) skip(`splat-transform is not installed (${record} is missing): run scripts/setup_node_tools.sh`);
    tool = fs.readFileSync(record, 'utf8').trim();
    if (!fs.existsSync(tool)) skip(`splat-transform is not installed ('${tool}', from ${record}, is missing): run scripts/setup_node_tools.sh`);
  }
  if (!fs.existsSync(tool)) usageError(`splat-transform not found at '${tool}' (run scripts/setup_node_tools.sh)`);
  const cli = fs.realpathSync(tool); // node_modules/.bin/splat-transform -> .../bin/cli.mjs
  let version = 'unknown version';
  try {
    version = JSON.parse(fs.readFileSync(path.join(path.dirname(cli), '..', 'package.json'), 'utf8')).version;
  } catch {
    // the version is only reported
  }
  return { cli, version };
}

// The PLY's format line, read from its header (not a parse of the data: that is the tool's job).
function plyFormat(file) {
  const fd = fs.openSync(file, 'r');
  const head = Buffer.alloc(4096);
  const n = fs.readSync(fd, head, 0, head.length, 0);
  fs.closeSync(fd);
  const text = head.subarray(0, n).toString('latin1');
  const match = /^format\s+(\S+)/m.exec(text);
  return text.startsWith('ply') && match ? match[1] : null;
}

async function readCsv(file) {
  const lines = readline.createInterface({ input: fs.createReadStream(file), crlfDelay: Infinity });
  let header = null;
  let ix = null;
  const result = { rows: 0, first: null, last: null, min: [Infinity, Infinity, Infinity], max: [-Infinity, -Infinity, -Infinity], nonFinite: 0, restColumns: 0 };
  for await (const line of lines) {
    if (header === null) {
      header = line.split(',');
      ix = ['x', 'y', 'z'].map((name) => header.indexOf(name));
      if (ix.some((i) => i < 0)) throw new Error(`the tool's CSV has no x,y,z columns (header: ${line.slice(0, 200)})`);
      result.restColumns = header.filter((name) => /^f_rest_[0-9]+$/.test(name)).length;
      continue;
    }
    if (line === '') continue;
    const cells = line.split(',');
    const p = ix.map((i) => Number(cells[i]));
    if (p.some((v) => !Number.isFinite(v))) ++result.nonFinite;
    if (result.first === null) result.first = p;
    result.last = p;
    for (let a = 0; a < 3; ++a) {
      result.min[a] = Math.min(result.min[a], p[a]);
      result.max[a] = Math.max(result.max[a], p[a]);
    }
    ++result.rows;
  }
  return result;
}

const opts = parseArgs(process.argv.slice(2));
const expect = expectations(opts);
if (!fs.existsSync(opts.ply)) usageError(`--ply: no file '${opts.ply}'`);
const tool = findTool(opts);

const failures = [];
const format = plyFormat(opts.ply);
if (format !== 'binary_little_endian') {
  process.stderr.write(`third_party_ply_check: FAIL: ${opts.ply} is '${format}', but splat-transform reads only binary_little_endian\n`);
  process.exit(1);
}

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'ipg-ply-check-'));
try {
  const csv = path.join(dir, 'gaussians.csv');
  const run = spawnSync(process.execPath, [tool.cli, '-q', '-w', opts.ply, csv], { encoding: 'utf8', maxBuffer: 64 << 20 });
  if (run.error || run.status !== 0 || !fs.existsSync(csv)) {
    process.stderr.write(`third_party_ply_check: FAIL: splat-transform ${tool.version} could not convert ${opts.ply} (exit ${run.status}${run.error ? ', ' + run.error.message : ''})\n${run.stdout}${run.stderr}`);
    process.exit(1);
  }
  const got = await readCsv(csv);

  if (got.rows !== expect.count) failures.push(`count: the tool read ${got.rows} Gaussians, expected ${expect.count}`);
  if (got.nonFinite > 0) failures.push(`${got.nonFinite} Gaussians have a non-finite position`);
  if (expect.sh_degree !== undefined) {
    const rest = 3 * ((expect.sh_degree + 1) ** 2 - 1);
    if (got.restColumns !== rest) failures.push(`f_rest: the tool read ${got.restColumns} coefficients, expected ${rest} (SH degree ${expect.sh_degree})`);
  }
  for (const key of ['first', 'last', 'min', 'max']) {
    if (expect[key] === undefined) continue;
    if (got[key] === null) {
      failures.push(`${key}: no Gaussians read`);
      continue;
    }
    const worst = Math.max(...got[key].map((v, a) => Math.abs(v - expect[key][a])));
    if (!(worst <= expect.tol)) failures.push(`${key} position: the tool read (${got[key].join(', ')}), expected (${expect[key].join(', ')}), off by ${worst} > ${expect.tol}`);
  }

  if (failures.length > 0) {
    process.stderr.write(`third_party_ply_check: FAIL (splat-transform ${tool.version}, ${opts.ply}):\n  ${failures.join('\n  ')}\n`);
    process.exitCode = 1;
  } else {
    const checked = ['count', ...['first', 'last', 'min', 'max'].filter((k) => expect[k] !== undefined)];
    if (expect.sh_degree !== undefined) checked.push('f_rest');
    process.stdout.write(`ok: splat-transform ${tool.version} read ${got.rows} Gaussians from ${opts.ply}; matched ${checked.join(', ')} (tol ${expect.tol})\n`);
  }
} finally {
  fs.rmSync(dir, { recursive: true, force: true });
}
