// `./scripts/start.sh` as a new user runs it, without a terminal: the
// administrator comes from the environment, the data goes to a fresh folder,
// the dashboard answers on the address the server says, Ctrl+C stops it, and
// a second start keeps the first administrator. The script builds what it
// needs itself (the release `mars` with its dashboard); run after that build
// (`cargo xtask release`), each start here only checks it is up to date.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdtempSync, existsSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { root, startBrowser, hydrated, pageErrors } from '../harness.mjs';

const data = mkdtempSync(join(tmpdir(), 'mars-start-'));
const first = { name: 'ana', password: 'a first long password' };
let browser;

after(async () => {
  await browser?.close();
  rmSync(data, { recursive: true, force: true });
});

/**
 * Runs start.sh with `env` added to a copy of this environment without any
 * MARS_ADMIN_* (stdin is /dev/null: no terminal). Resolves once the server
 * says where it listens, or once the script exits.
 */
function start(env, dataDir = data) {
  const base = Object.fromEntries(Object.entries(process.env).filter(([k]) => !k.startsWith('MARS_ADMIN_')));
  const proc = spawn('bash', [join(root, 'scripts', 'start.sh')], {
    env: { ...base, MARS_DATA_DIR: dataDir, MARS_LISTEN: '127.0.0.1:0', RUST_LOG: 'warn', ...env },
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let out = '';
  const exited = new Promise((r) => proc.on('exit', (code, signal) => r({ code, signal })));
  const ready = new Promise((resolveReady) => {
    const seen = (chunk) => {
      out += chunk.toString();
      const m = out.match(/mars: listening on (http:\/\/\S+)\r?\n/);
      if (m) resolveReady({ url: m[1].replace(/\/$/, '') });
    };
    proc.stdout.on('data', seen);
    proc.stderr.on('data', seen);
    exited.then((e) => resolveReady({ exit: e }));
  });
  return { proc, ready, exited, output: () => out };
}

/** Ctrl+C: the server stops by itself and exits 0. */
async function interrupt(run) {
  run.proc.kill('SIGINT');
  const timer = setTimeout(() => run.proc.kill('SIGKILL'), 15_000);
  const e = await run.exited;
  clearTimeout(timer);
  assert.deepEqual(e, { code: 0, signal: null }, `start.sh did not stop on Ctrl+C:\n${run.output()}`);
}

async function login(url, who) {
  return fetch(`${url}/api/v1/auth/login`, {
    method: 'POST',
    headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ username: who.name, password: who.password }),
  });
}

test('without a terminal or an administrator it says what to set, before building anything', async () => {
  const empty = mkdtempSync(join(tmpdir(), 'mars-start-none-'));
  for (const env of [{}, { MARS_ADMIN_NAME: 'ana' }]) {
    const run = start(env, empty);
    const r = await run.ready;
    assert.equal(r.exit?.code, 1, run.output());
    assert.match(run.output(), /start: .*set (both|MARS_ADMIN_NAME and MARS_ADMIN_PASSWORD)/);
    assert.doesNotMatch(run.output(), /preparing the models|xtask/, 'it began the setup');
  }
  assert.equal(existsSync(join(empty, 'mars.db')), false);
  rmSync(empty, { recursive: true, force: true });
});

test('the first start creates the administrator from the environment and serves the dashboard', { timeout: 20 * 60_000 }, async () => {
  const run = start({ MARS_ADMIN_NAME: first.name, MARS_ADMIN_PASSWORD: first.password });
  const r = await run.ready;
  assert.ok(r.url, `start.sh ended before serving (${JSON.stringify(r.exit)}):\n${run.output()}`);
  try {
    assert.match(run.output(), /created ana with roles \[Admin, Caregiver\]/);
    // The doorway fixture's analysis, shown before serving.
    assert.match(run.output(), /rule NarrowPassage: free width 0\.30 m < tau_w 0\.80 m/);
    assert.ok(existsSync(join(data, 'mars.db')), 'the database is not in MARS_DATA_DIR');
    browser = await startBrowser();
    const page = await browser.newPage();
    const errors = pageErrors(page);
    await page.goto(`${r.url}/sign-in`);
    await page.getByLabel('User name').fill(first.name);
    await page.getByLabel('Password').fill(first.password);
    await page.getByRole('button', { name: 'Sign in' }).click();
    await page.waitForURL(`${r.url}/?notice=*`);
    await hydrated(page);
    await page.getByRole('button', { name: 'Sign out' }).waitFor();
    assert.deepEqual(errors, []);
    await page.close();
  } finally {
    await interrupt(run);
  }
});

test('a second start keeps the first administrator and creates no other', { timeout: 20 * 60_000 }, async () => {
  const other = { name: 'bob', password: 'another long password' };
  const run = start({ MARS_ADMIN_NAME: other.name, MARS_ADMIN_PASSWORD: other.password });
  const r = await run.ready;
  assert.ok(r.url, `start.sh ended before serving (${JSON.stringify(r.exit)}):\n${run.output()}`);
  try {
    assert.match(run.output(), /1 account\(s\) already: no administrator created/);
    assert.equal((await login(r.url, first)).status, 200);
    assert.equal((await login(r.url, other)).status, 401);
  } finally {
    await interrupt(run);
  }
});
