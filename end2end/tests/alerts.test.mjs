// Alerts in a real browser against a real server: with the page open and
// notifications allowed, a robot's observation of someone on the floor
// raises a critical alert that shows a system notification and the open
// count in the title; the alert is acknowledged from its page by keyboard
// alone; an administrator adds a channel and a caregiver chooses it on
// their own page; axe finds nothing serious on these pages.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { startServer, startBrowser, signIn, axe, hydrated, artifacts, pageErrors, fileFallen } from '../harness.mjs';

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
  const errors = pageErrors(page);
  await signIn(page, server.url);
  await hydrated(page);
  // Granted already for this test's origin: the page says so instead of asking.
  await page.getByText('Alerts notify this browser').waitFor();

  // The robot files what its camera sees while the page is open: someone
  // lying on the floor (the sample photo of a person, turned a quarter, as
  // a camera sees a person who has fallen). The models read the posture.
  const id = await fileFallen(page, server.token);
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

test('an administrator adds a channel and a caregiver chooses it on their own page, by keyboard', async () => {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  const errors = pageErrors(page);
  await signIn(page, server.url);
  await page.goto(`${server.url}/settings/alerts`);
  await hydrated(page);
  assert.deepEqual(await axe(page), [], 'axe on /settings/alerts');
  await page.locator('#add-name').focus();
  await page.keyboard.type('family-phone');
  await page.locator('#add-kind').selectOption('ntfy');
  await page.locator('#add-url').focus();
  await page.keyboard.type('http://127.0.0.1:9/family');
  await page.locator('#add-thumbnail').check();
  await page.getByRole('button', { name: 'Add the channel' }).press('Enter');
  await page.waitForURL(/notice=channel_saved/);
  await page.getByText('Channel saved').waitFor();
  assert.match(await page.locator('table.channels').innerText(), /family-phone \(ntfy\), with thumbnails/);
  await page.screenshot({ path: join(artifacts, 'alert-channels.png'), fullPage: true });

  await page.goto(`${server.url}/settings/notifications`);
  await hydrated(page);
  assert.deepEqual(await axe(page), [], 'axe on /settings/notifications');
  await page.getByLabel('family-phone (ntfy)').check();
  await page.locator('#min-level').selectOption('critical');
  await page.locator('#quiet').focus();
  await page.keyboard.type('22:00-07:00');
  await page.getByRole('button', { name: 'Save' }).press('Enter');
  await page.waitForURL(/notice=contact_saved/);
  await page.getByText('You are told of critical alerts and above through family-phone').waitFor();
  await page.screenshot({ path: join(artifacts, 'my-notifications.png'), fullPage: true });
  assert.deepEqual(errors, []);
  await context.close();
});
