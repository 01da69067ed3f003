// The people around a home, in a real browser against a real server: a
// caregiver changes the password on their account page and the session
// left open on another browser ends; an administrator invites a relative as
// a viewer, who opens the one-time link, chooses a password, signs in, sees
// the analysis without its approve button (the API refuses the approval
// too) and takes on an alert; made a caregiver on the People page, she is
// offered the approval. By keyboard where a person types; axe finds
// nothing serious on these pages.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { startServer, startBrowser, signIn, axe, hydrated, uploadPhoto, artifacts, photos, pageErrors, fileFallen, admin } from '../harness.mjs';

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

const newPassword = 'a brand new long password';

test('changing the password on the account page signs the other browser out', async () => {
  const laptop = await browser.newContext({ viewport: { width: 1280, height: 900 }, userAgent: 'Laptop browser' });
  const tablet = await browser.newContext({ viewport: { width: 800, height: 1000 }, userAgent: 'Shared tablet browser' });
  const page = await laptop.newPage();
  const left = await tablet.newPage();
  const errors = pageErrors(page);
  await signIn(left, server.url);
  await signIn(page, server.url);
  // The account is one click from every page.
  await page.getByRole('link', { name: admin.name }).click();
  await page.waitForURL(`${server.url}/account`);
  await hydrated(page);
  const rows = page.locator('table.sessions tbody tr');
  assert.equal(await rows.count(), 2, 'both browsers are listed');
  assert.match(await page.locator('table.sessions').innerText(), /Laptop browser \(this one\)[\s\S]*Shared tablet browser/);
  assert.deepEqual(await axe(page), [], 'axe on /account');
  await page.screenshot({ path: join(artifacts, 'account.png'), fullPage: true });

  await page.locator('#current-password').focus();
  await page.keyboard.type(admin.password);
  await page.keyboard.press('Tab');
  await page.keyboard.type(newPassword);
  await page.keyboard.press('Enter');
  await page.waitForURL(/notice=password_changed/);
  await page.getByText('Password changed: every other session of yours was signed out.').waitFor();
  assert.equal(await rows.count(), 1, 'only this browser is left');

  // The tablet left signed in: its next page asks for sign-in, and the old password is wrong.
  await left.goto(`${server.url}/alerts`);
  await left.getByRole('heading', { name: 'Sign in' }).waitFor();
  assert.equal((await left.request.get(`${server.url}/api/v1/auth/me`)).status(), 401);
  await left.getByLabel('User name').fill(admin.name);
  await left.getByLabel('Password').fill(admin.password);
  await left.getByRole('button', { name: 'Sign in' }).click();
  await left.getByText('Wrong user name or password.').waitFor();
  assert.deepEqual(errors, []);
  await laptop.close();
  await tablet.close();
});

test('an invited viewer chooses a password, sees the analysis, takes on an alert and cannot approve', async () => {
  const me = { name: admin.name, password: newPassword };
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  const errors = pageErrors(page);
  await signIn(page, server.url, me);
  // Something to see: an analysis with a plan waiting for approval, and an alert.
  const analysis = await uploadPhoto(page, server.url, join(photos, 'dog.jpg'));
  await page.getByRole('button', { name: 'Approve and send to the robot' }).waitFor();
  const plan = (await (await page.request.get(`${server.url}/api/v1/analyses/${analysis}`)).json()).plan.id;
  await fileFallen(page, server.token);

  await page.goto(`${server.url}/people`);
  await hydrated(page);
  assert.deepEqual(await axe(page), [], 'axe on /people');
  await page.locator('#invite-name').focus();
  await page.keyboard.type('daughter');
  await page.getByLabel(/^Viewer/).check();
  await page.getByRole('button', { name: 'Invite', exact: true }).press('Enter');
  const shown = page.locator('code.invite-link');
  await shown.waitFor();
  const link = await shown.innerText();
  assert.match(link, new RegExp(`^${server.url}/invite/[0-9a-f]{64}$`));
  await page.screenshot({ path: join(artifacts, 'people.png'), fullPage: true });
  // Listed as waiting at once, while the link is still on the page; after
  // a reload the link is not shown again.
  const row = page.locator('tr[data-user="daughter"]');
  await row.waitFor();
  assert.match(await row.innerText(), /viewer[\s\S]*Waiting for its owner to choose a password/);
  assert.equal(await shown.count(), 1, 'the link stays while the table grows');
  await page.reload();
  assert.match(await row.innerText(), /viewer[\s\S]*Waiting for its owner to choose a password/);
  assert.equal(await page.locator('code.invite-link').count(), 0);

  // The daughter's own browser.
  const hers = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const her = await hers.newPage();
  const herErrors = pageErrors(her);
  await her.goto(link);
  assert.deepEqual(await axe(her), [], 'axe on /invite/TOKEN');
  await her.getByLabel(/^Password/).focus();
  await her.keyboard.type('my own long password');
  await her.keyboard.press('Enter');
  await her.waitForURL(`${server.url}/sign-in?notice=password_chosen`);
  await her.getByText('Password chosen: sign in with it now.').waitFor();
  // The link works once.
  await her.goto(link);
  await her.getByLabel(/^Password/).fill('somebody else entirely');
  await her.keyboard.press('Enter');
  await her.getByText(/This link was used already or has run out/).waitFor();

  await signIn(her, server.url, { name: 'daughter', password: 'my own long password' });
  await her.goto(`${server.url}/analyses/${analysis}`);
  await hydrated(her);
  await her.locator('section[aria-labelledby="risks-title"] ol.risks > li').first().waitFor();
  assert.equal(await her.getByRole('button', { name: 'Approve and send to the robot' }).count(), 0, 'no approve button for a viewer');
  assert.deepEqual(await axe(her), [], 'axe on the analysis as a viewer');
  const refused = await her.evaluate(async (plan) => {
    const session = await (await fetch('/api/v1/auth/me')).json();
    const r = await fetch(`/api/v1/plans/${plan}/approve`, {
      method: 'POST',
      headers: { 'content-type': 'application/json', 'x-csrf-token': session.csrf_token },
      body: JSON.stringify({ robot_id: 1 }),
    });
    return { status: r.status, body: await r.json() };
  }, plan);
  assert.equal(refused.status, 403);
  assert.match(refused.body.error, /caregiver/);

  // She takes the alert on, by keyboard.
  await her.goto(`${server.url}/alerts`);
  await hydrated(her);
  const alert = her.locator('table.alerts-table a', { hasText: 'lying on the floor' }).first();
  await alert.focus();
  await her.keyboard.press('Enter');
  await her.waitForURL(/\/alerts\/\d+$/);
  await her.locator('#ack-note').focus();
  await her.keyboard.type('I am next door, going now');
  await her.keyboard.press('Tab');
  await her.keyboard.press('Enter');
  await her.locator('dl.facts dt', { hasText: 'Taken on by' }).waitFor({ timeout: 10_000 });
  assert.match(await her.locator('dl.facts').innerText(), /user:daughter.*going now/s);
  // And the plan still waits for a caregiver.
  const still = await (await page.request.get(`${server.url}/api/v1/plans/${plan}`)).json();
  assert.equal(still.status, 'draft');

  // The administrator makes her a caregiver, by keyboard; her next page
  // offers the approval.
  await page.goto(`${server.url}/people`);
  await hydrated(page);
  const roles = page.locator('tr[data-user="daughter"]');
  for (const role of ['viewer', 'caregiver']) {
    await roles.getByLabel(role, { exact: true }).focus();
    await page.keyboard.press('Space');
  }
  await roles.getByRole('button', { name: 'Set the roles of daughter' }).focus();
  await page.keyboard.press('Enter');
  await page.waitForURL(/notice=roles_set/);
  assert.match(await page.locator('tr[data-user="daughter"]').innerText(), /caregiver/);
  assert.deepEqual(await axe(page), [], 'axe on /people after a change');
  await her.goto(`${server.url}/analyses/${analysis}`);
  await hydrated(her);
  await her.getByRole('button', { name: 'Approve and send to the robot' }).waitFor();
  assert.deepEqual(errors, []);
  assert.deepEqual(herErrors, []);
  await hers.close();
  await context.close();
});
