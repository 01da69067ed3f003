// A page left open across a server restart: its change stream breaks, the
// browser reconnects by itself, and the page, told it may have missed
// changes, fetches again what it shows: a robot registered while the
// server was down appears without a reload.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { startServer, restartServer, startBrowser, signIn, hydrated, mars } from '../harness.mjs';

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

test('after a dropped change stream the open page fetches what changed meanwhile', async () => {
  const page = await browser.newPage();
  await signIn(page, server.url);
  await page.goto(`${server.url}/robots`);
  await hydrated(page);
  const robot = (name) => page.locator('article.robot', { hasText: name });
  await robot('robo-1').waitFor();
  assert.equal(await robot('robo-9').count(), 0);
  const opened = await page.evaluate(() => performance.getEntriesByType('navigation').length);
  server = await restartServer(server, () => {
    mars(['add-robot', '--database', server.db, 'robo-9']);
  });
  await robot('robo-9').waitFor({ timeout: 30_000 });
  assert.equal(
    await page.evaluate(() => performance.getEntriesByType('navigation').length),
    opened,
    'the page was not reloaded',
  );
  await page.close();
});
