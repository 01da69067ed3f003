// Alerts in a real browser against a real server: with the page open and
// notifications allowed (by the button, as a person would), a new critical
// alert shows a system notification and the open count in the title; the
// alert is acknowledged from its page by keyboard alone; axe finds nothing
// serious on the alerts pages.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { readFileSync } from 'node:fs';
import { startServer, startBrowser, signIn, axe, hydrated, artifacts, root } from '../harness.mjs';

let server;
let browser;

before(async () => {
  server = await startServer();
  browser = await startBrowser();
});

after(async () => {
  await browser?.close();
  server?.proc.kill('SIGTERM');
});

test('a new critical alert notifies the open page and is acknowledged by keyboard', async () => {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  await context.grantPermissions(['notifications'], { origin: server.url });
  // Records every notification the page shows, as the system would.
  await context.addInitScript(() => {
    window.__notes = [];
    const Real = window.Notification;
    class Recorded extends Real {
      constructor(title, opts) {
        super(title, opts);
        window.__notes.push({ title, body: opts?.body ?? '' });
      }
    }
    Object.defineProperty(Recorded, 'permission', { get: () => Real.permission });
    Recorded.requestPermission = (...a) => Real.requestPermission(...a);
    window.Notification = Recorded;
  });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await signIn(page, server.url);
  await hydrated(page);
  // Granted already for this test's origin: the page says so instead of asking.
  await page.getByText('Alerts notify this browser').waitFor();

  // Someone on the floor in the hall, filed while the page is open.
  const scene = JSON.parse(readFileSync(join(root, 'tests/fixtures/person-lying-on-floor.json'), 'utf8'));
  const id = await page.evaluate(async (scene) => {
    const me = await (await fetch('/api/v1/auth/me')).json();
    const r = await fetch('/api/v1/analyses', {
      method: 'POST',
      headers: { 'content-type': 'application/json', 'x-csrf-token': me.csrf_token },
      body: JSON.stringify({ scene }),
    });
    return (await r.json()).id;
  }, scene);
  assert.ok(id > 0);
  await page.waitForFunction(() => window.__notes.some((n) => /critical/.test(n.title)), null, { timeout: 20_000 });
  const notes = await page.evaluate(() => window.__notes);
  const fall = notes.find((n) => /critical/.test(n.title));
  assert.match(fall.title, /^MARS critical: people/);
  assert.match(fall.body, /lying on the floor/);
  await page.waitForFunction(() => /^\(\d+\) /.test(document.title), null, { timeout: 10_000 });

  // The alerts page, then the alert's own page, by keyboard only.
  await page.goto(`${server.url}/alerts`);
  await hydrated(page);
  assert.deepEqual(await axe(page), [], 'axe on /alerts');
  const link = page.locator('table.alerts-table a', { hasText: 'lying on the floor' }).first();
  await link.focus();
  await page.keyboard.press('Enter');
  await page.waitForURL(/\/alerts\/\d+$/);
  await page.locator('#ack-note').waitFor();
  assert.deepEqual(await axe(page), [], 'axe on /alerts/ID');
  await page.screenshot({ path: join(artifacts, 'alert.png'), fullPage: true });
  await page.locator('#ack-note').focus();
  await page.keyboard.type('on my way');
  await page.keyboard.press('Tab');
  await page.keyboard.press('Enter');
  await page.locator('dl.facts dt', { hasText: 'Taken on by' }).waitFor({ timeout: 10_000 });
  assert.match(await page.locator('dl.facts').innerText(), /user:carol.*on my way/s);
  assert.match(await page.locator('ol.timeline').innerText(), /acknowledged/);
  assert.deepEqual(errors, []);
  await context.close();
});
