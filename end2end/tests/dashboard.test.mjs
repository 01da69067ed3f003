// The caregiver's day in a real browser against a real server: sign in,
// upload a real photo, see hazards drawn and risks ranked, move a threshold
// and watch the ranking change before saving, approve, and watch a
// simulated robot lease and ack the commands. Also: a rejected plan never
// reaches a robot (without JavaScript), a non-image upload shows an error
// and keeps the page usable, and every page passes axe-core.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { readFileSync, writeFileSync } from 'node:fs';
import { startServer, startBrowser, signIn, axe, runRobot, hydrated, uploadPhoto, artifacts, photos, pageErrors } from '../harness.mjs';

let server;
let browser;
const pagesChecked = new Map();

before(async () => {
  server = await startServer();
  browser = await startBrowser();
});

after(async () => {
  await browser?.close();
  server?.proc.kill('SIGTERM');
});

async function shot(page, name) {
  await page.screenshot({ path: join(artifacts, `${name}.png`), fullPage: true });
}

async function accessible(page, name) {
  const violations = await axe(page);
  pagesChecked.set(name, violations.length);
  assert.deepEqual(violations, [], `${name}: serious or critical accessibility violations`);
}

test('upload, hazards, live re-ranking, approval, and a robot carrying it out', async () => {
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  const errors = pageErrors(page);
  await signIn(page, server.url);
  await page.waitForFunction(() => document.querySelector('header nav a') !== null);
  await shot(page, 'home');
  await accessible(page, 'home');

  // Upload a real photo (768x576, cars, a dog, a bicycle, a truck).
  await page.goto(`${server.url}/upload`);
  await shot(page, 'upload');
  await accessible(page, 'upload');
  const id = await uploadPhoto(page, server.url, join(photos, 'dog.jpg'));

  // Hazards drawn over the photo and risks ranked, each saying why.
  const risks = page.locator('section[aria-labelledby="risks-title"] ol.risks > li');
  await risks.first().waitFor();
  assert.equal(await risks.count(), 3, 'three unknown objects are ranked');
  assert.equal(await page.locator('.ov-risks circle').count(), 3);
  assert.ok(await page.locator('.ov-objects rect').count() >= 4, 'object boxes drawn');
  assert.match(await risks.first().innerText(), /High/);
  assert.match(await risks.first().locator('.why').innerText(), /unknown_object|outside the known categories/);
  // The overlay toggles hide a layer.
  await page.getByLabel(/^ ?Objects/).uncheck();
  assert.equal(await page.locator('.ov-objects').isVisible(), false);
  await page.getByLabel(/^ ?Objects/).check();
  await shot(page, 'analysis');
  await accessible(page, 'analysis');

  // Profiles: raise min_confidence; the ranking changes in the browser before saving.
  const saves = [];
  page.on('request', (r) => { if (r.method() === 'PUT') saves.push(r.url()); });
  await page.goto(`${server.url}/profiles?analysis=${id}`);
  const live = page.locator('.live ol.risks > li');
  await hydrated(page);
  assert.equal(await live.count(), 3);
  const before = await live.allInnerTexts();
  await page.locator('#t-min_confidence').fill('0.65');
  await page.waitForFunction(() => document.querySelectorAll('.live ol.risks > li').length === 1);
  const afterTexts = await live.allInnerTexts();
  assert.notDeepEqual(afterTexts, before);
  assert.match(afterTexts[0], /car/);
  assert.match(await page.locator('.live .hint').innerText(), /unsaved thresholds; 3 before/);
  assert.deepEqual(saves, [], 'nothing saved while the slider moves');
  await shot(page, 'profiles');
  await accessible(page, 'profiles');
  // Saving makes a new version.
  await page.getByRole('button', { name: 'Save as a new version' }).click();
  await page.getByText(/Saved as version 2/).waitFor();
  assert.equal(saves.length, 1);
  // And back to the default, so later uploads are judged as before.
  await page.locator('#t-min_confidence').fill('0.35');
  await page.waitForFunction(() => document.querySelectorAll('.live ol.risks > li').length === 3);
  await page.getByRole('button', { name: 'Save as a new version' }).click();
  await page.getByText(/Saved as version 3/).waitFor();

  // Approve the plan for robo-1.
  const apiCalls = [];
  page.on('request', (r) => { if (r.url().includes('/api/v1/')) apiCalls.push(r.url()); });
  await page.goto(`${server.url}/analyses/${id}`);
  await page.getByLabel('Robot to carry it out').selectOption({ label: 'robo-1 (robot 1)' });
  await page.getByRole('button', { name: 'Approve and send to the robot' }).click();
  await page.getByText('Plan approved: its commands are queued for the robot.').waitFor();
  await hydrated(page);
  const status = page.locator('.plan-status');
  assert.equal(await status.getAttribute('data-status'), 'queued');
  const commands = page.locator('ol.commands > li');
  await commands.first().waitFor();
  assert.ok(await commands.count() >= 1, 'the commands are listed');
  assert.equal(await commands.first().getAttribute('data-status'), 'queued');

  // The simulated robot leases, reports feedback on each command as it
  // runs (in real time here: a spoken alert takes 3 s), and acks; the page
  // follows without a reload.
  const robot = runRobot(server.url, server.token, ['--speed', '1']);
  const feedback = page.locator('ol.commands > li[data-status="leased"] .feedback');
  await feedback.first().waitFor({ timeout: 30_000 });
  assert.match(await feedback.first().innerText(), /about \d+ s, 0 recoveries \(reported .* UTC\)/);
  await page.waitForFunction(() => document.querySelector('ol.commands > li')?.dataset.status === 'done', null, { timeout: 60_000 });
  await page.waitForFunction(() => document.querySelector('.plan-status')?.dataset.status === 'done', null, { timeout: 60_000 });
  assert.match(await commands.first().innerText(), /Command 0: done \(deliveries: 1\)/);
  const out = await robot;
  // The page followed the server's change events, not a timer: with
  // nothing happening it asks nothing.
  assert.ok(apiCalls.some((u) => u.endsWith('/api/v1/events')), 'the page listens to /api/v1/events');
  await page.waitForTimeout(1000); // the robot's last report (offline) may still be heard
  const quiet = apiCalls.length;
  await page.waitForTimeout(3000);
  assert.deepEqual(apiCalls.slice(quiet), [], 'an idle page does not poll');
  assert.match(out, /lease|command/i);
  await shot(page, 'analysis-done');

  for (const [name, path] of [['approvals', '/approvals'], ['robots', '/robots'], ['audit', '/audit']]) {
    await page.goto(`${server.url}${path}`);
    await shot(page, name);
    await accessible(page, name);
  }
  const audit = await page.locator('table.audit').innerText();
  for (const action of ['approve', 'lease', 'ack', 'login']) assert.match(audit, new RegExp(action));
  assert.deepEqual(errors, [], 'no script errors');
  await page.close();
});

test('a robot files what it sees; the caregiver approves; the robot carries it out', async () => {
  // The simulated robot files an RGB-D frame of its ray-cast doorway world
  // (a doorway 0.80 m wide, the robot 0.2 m behind its camera at (1.0, 0.3)).
  const filed = await runRobot(server.url, server.token, ['--observe-world']);
  const m = filed.match(/observation of world\.png filed: analysis (\d+), (\d+) risks \(\d+ High\), (\d+) things not checked, plan (plan-\d+)/);
  assert.ok(m, `the robot says what became of its observation: ${filed}`);
  const id = Number(m[1]);
  assert.ok(Number(m[3]) > 0, 'the robot hears that some of the view could not be checked');
  const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  await signIn(page, server.url);
  await page.goto(`${server.url}/analyses/${id}`);
  // Where it was seen from, the robot's place, the doorway measured in depth.
  const seen = await page.locator('p.viewpoint').innerText();
  assert.match(seen, /Seen by robot 1 at .* UTC: its camera at \(1\.00, 0\.30\) m in its map frame, 1\.00 m up; the robot stood at \(0\.80, 0\.30\) m\./);
  const width = Number(seen.match(/walkway-1 (\d\.\d\d) m wide \(measured in depth\)/)?.[1]);
  assert.ok(Math.abs(width - 0.8) <= 0.1, `the doorway is 0.80 m; the page says ${seen}`);
  assert.match(await page.locator('.meta').innerText(), /by robot:1 .* measured with a depth map/);
  await accessible(page, 'analysis-observed');
  // Approve it for the robot that filed it; it runs with feedback on the page.
  await page.getByLabel('Robot to carry it out').selectOption({ label: 'robo-1 (robot 1)' });
  await page.getByRole('button', { name: 'Approve and send to the robot' }).click();
  await page.getByText('Plan approved: its commands are queued for the robot.').waitFor();
  await hydrated(page);
  // The robots page, open beside it, follows the robot live too.
  const fleet = await browser.newPage();
  await signIn(fleet, server.url);
  await fleet.goto(`${server.url}/robots`);
  await hydrated(fleet);
  const robot = runRobot(server.url, server.token, ['--speed', '1']);
  const feedback = page.locator('ol.commands > li[data-status="leased"] .feedback');
  await feedback.first().waitFor({ timeout: 30_000 });
  await fleet.locator('article.robot p.running').first().waitFor({ timeout: 30_000 });
  assert.match(await fleet.locator('article.robot p.running').first().innerText(), new RegExp(`Running command \\d+ of ${m[4]}`));
  await page.waitForFunction(() => document.querySelector('.plan-status')?.dataset.status === 'done', null, { timeout: 90_000 });
  await robot;
  await fleet.waitForFunction(() => !document.querySelector('article.robot p.running'), null, { timeout: 30_000 });
  await fleet.close();
  await shot(page, 'analysis-observed-done');
  await page.close();
});

test('without JavaScript: read, reject, and the rejected plan never reaches a robot', async () => {
  const ctx = await browser.newContext({ javaScriptEnabled: false });
  const page = await ctx.newPage();
  await signIn(page, server.url);
  // Upload works as a plain multipart form too.
  const id = await uploadPhoto(page, server.url, join(photos, 'giraffe.jpg'));
  assert.equal(await page.locator('ol.risks > li').count(), 2);
  assert.ok(await page.locator('.ov-risks circle').count() === 2, 'overlay is server-rendered');
  await page.getByLabel('Why reject (required)').fill('the giraffe is a toy');
  await page.getByRole('button', { name: 'Reject' }).click();
  await page.getByText('Plan rejected: nothing was sent to a robot.').waitFor();
  assert.equal(await page.locator('.plan-status').getAttribute('data-status'), 'rejected');
  // A second decision on the same plan is refused with the reason.
  const again = await page.request.post(`${server.url}/ui/plans/plan-${id}/approve`, {
    form: { csrf: await page.locator('input[name=csrf]').first().inputValue(), back: `/analyses/${id}`, robot_id: '1' },
    maxRedirects: 0,
  });
  assert.equal(again.status(), 303);
  // The redirect carries a code; the page says it in fixed words and shows
  // who decided what, never text from the address.
  const back = new URL(again.headers().location, server.url);
  assert.equal(back.searchParams.get('error'), 'already_decided');
  await page.goto(back.href);
  await page.getByText('This plan was decided or changed already').waitFor();
  assert.match(await page.locator('.decision').innerText(), /rejected \(by user:carol: the giraffe is a toy\)/);
  // The robot's queue has nothing of it.
  const lease = await fetch(`${server.url}/api/v1/robot/lease?wait_s=0`, {
    method: 'POST', headers: { authorization: `Bearer ${server.token}` },
  });
  assert.equal(lease.status, 204, `nothing to lease, got ${await lease.text()}`);
  await ctx.close();
});

test('a non-image upload shows an error and keeps the page usable', async () => {
  const page = await browser.newPage();
  await page.goto(`${server.url}/sign-in`);
  await shot(page, 'sign-in');
  await accessible(page, 'sign-in');
  await signIn(page, server.url);
  await page.goto(`${server.url}/upload`);
  await hydrated(page);
  const notes = join(artifacts, 'notes.txt');
  writeFileSync(notes, 'this is not a photo of a room');
  await page.locator('#photos').setInputFiles(notes);
  await page.getByRole('button', { name: 'Upload and analyse' }).click();
  const alert = page.getByRole('alert');
  await alert.waitFor();
  assert.match(await alert.innerText(), /notes\.txt: /);
  assert.match(page.url(), /\/upload/);
  await shot(page, 'upload-error');
  // Still usable: a real photo, dropped on the drop zone, goes through from the same page.
  const bytes = [...readFileSync(join(photos, 'person.jpg'))];
  await page.evaluate((b) => {
    const dt = new DataTransfer();
    dt.items.add(new File([new Uint8Array(b)], 'person.jpg', { type: 'image/jpeg' }));
    document.querySelector('label.drop').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
  }, bytes);
  await page.locator('ul.chosen li', { hasText: 'person.jpg' }).waitFor();
  await page.getByRole('button', { name: 'Upload and analyse' }).click();
  await page.waitForURL(/\/analyses\/\d+/, { timeout: 60_000 });
  await page.close();
});

test('phone width: every page reflows to one column', async () => {
  const page = await browser.newPage({ viewport: { width: 390, height: 844 } });
  await signIn(page, server.url);
  // An analysis of its own: the test does not lean on another's data.
  const id = await uploadPhoto(page, server.url, join(photos, 'person.jpg'));
  for (const path of ['/', '/upload', `/analyses/${id}`, '/profiles', '/approvals', '/robots', '/audit']) {
    await page.goto(`${server.url}${path}`);
    await page.locator('main h1').first().waitFor();
    await page.waitForLoadState('networkidle');
    const wide = await page.evaluate(() => [...document.querySelectorAll('body *')]
      .filter((e) => e.getBoundingClientRect().right > 400 && !e.closest('.table-wrap'))
      .slice(0, 5).map((e) => `${e.tagName}.${e.className}`));
    const width = await page.evaluate(() => document.documentElement.scrollWidth);
    assert.ok(width <= 390, `${path}: no horizontal scrolling at phone width (page is ${width}px wide: ${wide.join(', ')})`);
    await shot(page, path === '/' ? 'phone-home' : `phone${path.replace(/\d+$/, 'N').replaceAll('/', '-')}`);
  }
  await page.close();
});

test('robots: a token is shown once; emergency stop and resume from the page', async () => {
  const page = await browser.newPage();
  await signIn(page, server.url);
  await page.goto(`${server.url}/robots`);
  await hydrated(page);
  await page.getByLabel('Name').fill('robo-2');
  await page.getByRole('button', { name: 'Register' }).click();
  const token = (await page.locator('code.token').innerText()).trim();
  assert.match(token, /^mars_[0-9a-f]{64}$/);
  const lease = (t) => fetch(`${server.url}/api/v1/robot/lease?wait_s=0`, {
    method: 'POST', headers: { authorization: `Bearer ${t}` },
  });
  assert.equal((await lease(token)).status, 204, 'the new token works and its queue is empty');
  await page.reload();
  assert.equal(await page.locator('code.token').count(), 0, 'the token is not shown again');
  assert.doesNotMatch(await page.content(), new RegExp(token));
  await page.getByRole('button', { name: 'Emergency stop robo-2' }).click();
  await page.getByText(/Emergency stop: the robot's commands are cancelled/).waitFor();
  assert.match(await page.locator('article.robot.stopped').innerText(), /robo-2[\s\S]*Emergency stop since/);
  assert.equal((await lease(token)).status, 423, 'a stopped robot gets nothing');
  await page.getByRole('button', { name: 'Resume robo-2' }).click();
  await page.getByText('Robot resumed.').waitFor();
  assert.equal((await lease(token)).status, 204);
  await page.close();
});

test('keyboard only: skip link, sign in, and the approval form in focus order', async () => {
  const ctx = await browser.newContext();
  const page = await ctx.newPage();
  await page.goto(`${server.url}/sign-in`);
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.textContent), 'Skip to content');
  await page.keyboard.press('Enter');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'main');
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'username');
  await page.keyboard.type('carol');
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'password');
  await page.keyboard.type('correct horse battery');
  await page.keyboard.press('Enter');
  await page.waitForURL(`${server.url}/?notice=*`);
  // Every control of the analysis page is reachable, in reading order (an
  // analysis of its own: the test does not lean on another's data).
  const id = await uploadPhoto(page, server.url, join(photos, 'dog.jpg'));
  await page.goto(`${server.url}/analyses/${id}`);
  await page.locator('ol.risks > li').first().waitFor();
  const seen = [];
  for (let i = 0; i < 60; i++) {
    await page.keyboard.press('Tab');
    seen.push(await page.evaluate(() => {
      const e = document.activeElement;
      const s = getComputedStyle(e);
      return { tag: e.tagName, id: e.id || e.textContent.trim().slice(0, 30), outline: s.outlineStyle !== 'none' };
    }));
  }
  const ids = seen.map((s) => s.id);
  assert.ok(ids.indexOf('show-objects') >= 0 && ids.indexOf('show-objects') < ids.indexOf('show-path'));
  const unseen = seen.filter((s) => s.tag !== 'BODY' && !s.outline);
  assert.deepEqual(unseen, [], 'focus is always visible');
  await ctx.close();
});

test('sign out: the button ends the session, for the pages and the API alike', async () => {
  const ctx = await browser.newContext();
  const page = await ctx.newPage();
  const errors = pageErrors(page);
  await signIn(page, server.url);
  await hydrated(page);
  const me = () => page.evaluate(async () => (await fetch('/api/v1/auth/me')).status);
  assert.equal(await me(), 200, 'signed in');
  const before = await ctx.cookies();
  await page.getByRole('button', { name: 'Sign out' }).click();
  await page.waitForURL(`${server.url}/sign-in?notice=*`);
  await page.getByText('Signed out.').waitFor();
  assert.equal(await me(), 401, 'the API no longer knows the session');
  // The old cookie, sent again, is refused: the session ended on the server.
  const old = before.find((c) => c.name.includes('session'));
  assert.ok(old, `a session cookie: ${before.map((c) => c.name)}`);
  const again = await fetch(`${server.url}/api/v1/auth/me`, { headers: { cookie: `${old.name}=${old.value}` } });
  assert.equal(again.status, 401);
  await page.goto(`${server.url}/approvals`);
  await page.getByRole('link', { name: 'Sign in' }).first().waitFor();
  assert.deepEqual(errors, []);
  await ctx.close();
});
