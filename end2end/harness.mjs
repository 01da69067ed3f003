// Starts a real `mars serve` on a fresh SQLite database with an admin and
// a robot, and a headless Debian Chromium driven by playwright-core.
import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, existsSync, readFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
export const root = resolve(here, '..');
export const bin = process.env.MARS_BIN ?? join(root, 'target/debug/mars');
// The simulated robot, a binary of its own (clients/sim).
export const simBin = process.env.MARS_SIM_BIN ?? join(root, 'target/debug/mars-sim');
// MARS_SITE=embedded: the binary serves the site attached to it
// (`cargo xtask release`), run from its own folder with nothing beside it.
export const site = process.env.MARS_SITE ?? join(root, 'target/site');
const embedded = site === 'embedded';
export const models = process.env.MARS_MODELS_DIR ?? join(root, 'models');
export const artifacts = join(here, 'artifacts');
export const photos = '/usr/share/darknet/data';
export const admin = { name: 'carol', password: 'correct horse battery' };

export async function startServer() {
  const needed = [['mars binary', bin], ['mars-sim binary', simBin], ['models', models]];
  if (!embedded) needed.push(['site', join(site, 'pkg')]);
  for (const [what, path] of needed) {
    if (!existsSync(path)) throw new Error(`${what} missing at ${path}: run ./scripts/test.sh`);
  }
  mkdirSync(artifacts, { recursive: true });
  const dir = mkdtempSync(join(tmpdir(), 'mars-e2e-'));
  const db = `sqlite://${dir}/mars.db`;
  execFileSync(bin, ['create-admin', '--database', db, admin.name], { env: serverEnv, cwd: serverCwd });
  const out = execFileSync(bin, ['add-robot', '--database', db, 'robo-1'], { env: serverEnv, cwd: serverCwd }).toString();
  const token = out.match(/token: (\S+)/)?.[1];
  if (!token) throw new Error(`no token in: ${out}`);
  // Port 0: the system picks a free one, and the server says which.
  return serve({ db, dir, token }, 0);
}

const serverEnv = { ...process.env, MARS_ADMIN_PASSWORD: admin.password, RUST_LOG: 'warn' };
const serverCwd = embedded ? dirname(bin) : process.cwd();

/**
 * Stops `server`, runs `whileDown`, and starts `mars serve` again on the
 * same database and port (pages open on it reconnect by themselves); the
 * new server.
 */
export async function restartServer(server, whileDown = () => {}) {
  const exited = new Promise((r) => server.proc.once('exit', r));
  server.proc.kill('SIGTERM');
  const stopped = await Promise.race([exited.then(() => true),
    new Promise((r) => setTimeout(() => r(false), 15_000))]);
  if (!stopped) {
    server.proc.kill('SIGKILL');
    throw new Error('mars serve did not stop within 15 s of SIGTERM');
  }
  whileDown();
  return serve(server, Number(new URL(server.url).port));
}

/** Runs `mars` with `args` on the server's database, as its owner would. */
export function mars(args) {
  return execFileSync(bin, args, { env: serverEnv, cwd: serverCwd }).toString();
}

async function serve({ db, dir, token }, port) {
  const siteArgs = embedded ? [] : ['--site', site];
  const proc = spawn(bin, ['serve', '--database', db, '--listen', `127.0.0.1:${port}`,
    ...siteArgs, '--models', models, '--lease-s', '10'], { env: serverEnv, cwd: serverCwd, stdio: ['ignore', 'inherit', 'pipe'] });
  const url = await new Promise((resolveUrl, reject) => {
    let seen = '';
    const timer = setTimeout(() => reject(new Error(`mars serve did not say where it listens: ${seen}`)), 60_000);
    proc.on('exit', (code) => reject(new Error(`mars serve exited (${code}): ${seen}`)));
    proc.stderr.on('data', (chunk) => {
      process.stderr.write(chunk);
      seen += chunk.toString();
      // A whole line: a chunk may end inside the address.
      const m = seen.match(/mars: listening on (http:\/\/\S+)\r?\n/);
      if (m) {
        clearTimeout(timer);
        resolveUrl(m[1].replace(/\/$/, ''));
      }
    });
  });
  for (let i = 0; i < 300; i++) {
    try {
      const r = await fetch(`${url}/api/v1/status`);
      if (r.ok) return { url, db, token, proc, dir };
    } catch { /* not up yet */ }
    await new Promise((r) => setTimeout(r, 100));
  }
  proc.kill();
  throw new Error('mars serve did not start');
}

export async function startBrowser() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
}

/** Uploads `file` on the upload page; the new analysis's id. */
export async function uploadPhoto(page, url, file) {
  await page.goto(`${url}/upload`);
  await page.locator('#photos').setInputFiles(file);
  await page.getByRole('button', { name: 'Upload and analyse' }).click();
  await page.waitForURL(/\/analyses\/\d+/, { timeout: 60_000 });
  return Number(page.url().match(/analyses\/(\d+)/)[1]);
}

/** Signs `who` (the administrator unless said) in on the sign-in page. */
export async function signIn(page, url, who = admin) {
  await page.goto(`${url}/sign-in`);
  await page.getByLabel('User name').fill(who.name);
  await page.getByLabel('Password').fill(who.password);
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.waitForURL(`${url}/?notice=*`);
}

/**
 * The page's script errors as they come, and every script or other part
 * the page's Content-Security-Policy refused (the dashboard's own code must
 * never need an exception to it).
 */
export function pageErrors(page) {
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  page.on('console', (m) => {
    if (/Content.Security.Policy/i.test(m.text())) {
      const at = m.location();
      errors.push(`${at.url}:${at.lineNumber} (page ${page.url()}): ${m.text()}`);
    }
  });
  return errors;
}

let axeSource;

/** Runs axe-core on the page; returns the serious and critical violations. */
export async function axe(page) {
  // Evaluated through the browser's debugging protocol: a script tag would
  // be inline, which the page's policy refuses.
  axeSource ??= readFileSync(join(here, 'node_modules/axe-core/axe.min.js'), 'utf8');
  await page.evaluate(axeSource);
  const result = await page.evaluate(async () => await window.axe.run(document, {
    runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa', 'wcag21a', 'wcag21aa', 'best-practice'] },
  }));
  return result.violations
    .filter((v) => v.impact === 'serious' || v.impact === 'critical')
    .map((v) => `${v.id} (${v.impact}): ${v.help} — ${v.nodes.map((n) => n.target.join(' ')).slice(0, 3).join(', ')}`);
}

/** Runs `mars-sim` (with `extra` flags) until its queue stays empty; resolves with its output. */
export function runRobot(url, token, extra = []) {
  return new Promise((resolveRun, reject) => {
    const p = spawn(simBin, ['--server', url, '--token', token, '--idle-polls', '2', '--wait-s', '1', ...extra],
      { env: { ...process.env, RUST_LOG: 'info' } });
    let out = '';
    p.stdout.on('data', (d) => { out += d; });
    p.stderr.on('data', (d) => { out += d; });
    p.on('error', reject);
    p.on('exit', (code) => (code === 0 ? resolveRun(out) : reject(new Error(`mars-sim exited ${code}: ${out}`))));
  });
}

/** Waits until the page is hydrated (the wasm answers to input). */
export async function hydrated(page) {
  await page.locator('body[data-hydrated="true"]').waitFor({ timeout: 60_000 });
}

/**
 * Files, as the robot of `token` would from `page`'s origin, what its
 * camera sees of someone lying on the floor: the sample photo of a person,
 * turned a quarter, as a camera sees a person who has fallen (the models
 * read the posture). The analysis's id.
 */
export async function fileFallen(page, token) {
  const photo = readFileSync(join(photos, 'person.jpg')).toString('base64');
  return page.evaluate(async ({ photo, token }) => {
    const bytes = Uint8Array.from(atob(photo), (c) => c.charCodeAt(0));
    const bitmap = await createImageBitmap(new Blob([bytes], { type: 'image/jpeg' }));
    const canvas = document.createElement('canvas');
    canvas.width = bitmap.height;
    canvas.height = bitmap.width;
    const g = canvas.getContext('2d');
    g.translate(canvas.width, 0);
    g.rotate(Math.PI / 2);
    g.drawImage(bitmap, 0, 0);
    const turned = await new Promise((ok) => canvas.toBlob(ok, 'image/jpeg', 0.92));
    const observation = {
      captured_ms: Date.now(), frame_id: 'map',
      camera: { x_m: 0, y_m: 0, z_m: 0.9, yaw_rad: 0, pitch_rad: 0.2 },
      robot: { x_m: 0, y_m: 0, yaw_rad: 0 },
    };
    const form = new FormData();
    form.append('observation', new Blob([JSON.stringify(observation)], { type: 'application/json' }));
    form.append('photo', turned, 'frame.jpg');
    const r = await fetch('/api/v1/robot/observations', {
      method: 'POST', headers: { authorization: `Bearer ${token}` }, body: form, credentials: 'omit',
    });
    const answer = await r.json();
    if (!r.ok) throw new Error(JSON.stringify(answer));
    return answer.analysis_id;
  }, { photo, token });
}
