// Honest analyses in a real browser against a real server and real photos:
// the page says what MARS could not check (and that seeing a
// person standing does not rule out someone on the floor), and the
// caregiver corrects and completes the scene:
// dismiss a false detection with a reason (and the room remembers it), set
// the posture, draw a missed cable with the mouse, place the person by
// keyboard, answer "stairs: yes". Each correction makes a new version.
// Then the room is erased from the home page, once its alerts are resolved.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { readFileSync } from 'node:fs';
import { startServer, startBrowser, signIn, axe, hydrated, artifacts, photos, pageErrors } from '../harness.mjs';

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

const idOf = (page) => Number(page.url().match(/analyses\/(\d+)/)[1]);

/** Waits for the new version a correction form leads to; its id. */
async function newVersion(page, previous) {
  await page.waitForURL((u) => {
    const m = u.pathname.match(/analyses\/(\d+)/);
    return m && Number(m[1]) !== previous;
  }, { timeout: 60_000 });
  await page.getByText('Correction applied').waitFor();
  return idOf(page);
}

async function upload(page, file, room) {
  await page.goto(`${server.url}/upload`);
  await page.locator('#photos').setInputFiles(file);
  await page.getByLabel(/^Room/).selectOption({ label: room });
  await page.getByRole('button', { name: 'Upload and analyse' }).click();
  await page.waitForURL(/\/analyses\/\d+/, { timeout: 60_000 });
  await page.locator('#coverage-title').waitFor();
  return idOf(page);
}

const risks = (page) => page.locator('section[aria-labelledby="risks-title"] ol.risks > li');

test('say what was not checked, then correct and complete the scene by keyboard and mouse', async () => {
  const page = await browser.newPage({ viewport: { width: 1280, height: 1000 } });
  const errors = pageErrors(page);
  await signIn(page, server.url);

  // A room to remember things in, made on the upload page.
  await page.goto(`${server.url}/upload`);
  await page.getByLabel(/^New room/).fill('hall');
  await page.getByRole('button', { name: 'Make the room' }).click();
  await page.getByText('Room made.').waitFor();

  // darknet's person.jpg: a person the detector sees (0.94), standing by
  // her joints, a horse also read as a sheep (0.43), two dogs. Standing is
  // not "no one has fallen": people lying are often missed, so it is asked.
  let id = await upload(page, join(photos, 'person.jpg'), 'hall (0 facts)');
  const coverage = page.locator('section.coverage');
  assert.match(await coverage.innerText(), /MARS could not check — please check these/);
  assert.match(await coverage.locator('ul.unchecked li[data-family="people"]').innerText(), /person-1 standing and no one lying/);
  assert.equal(await risks(page).filter({ hasText: /Look at the person/ }).count(), 0, 'her posture is known');
  for (const family of ['people', 'stairs', 'passages', 'wet_floor', 'out_of_reach']) {
    assert.equal(await coverage.locator(`ul.unchecked li[data-family="${family}"]`).count(), 1, family);
  }
  // Not accepted with full marks, and the decision box lists what is unresolved before the approve button.
  assert.match(await page.locator('section[aria-labelledby="scores-title"]').innerText(), /best effort, not accepted/);
  const decision = await page.locator('section.decision').innerHTML();
  assert.ok(decision.indexOf('class="unresolved"') >= 0, 'unresolved items are listed');
  assert.ok(decision.indexOf('class="unresolved"') < decision.indexOf('Approve and send'), 'before the approve button');
  assert.match(await page.locator('.decision .unresolved').innerText(), /Unresolved \(7\)/);
  await page.screenshot({ path: join(artifacts, 'honest-analysis.png'), fullPage: true });
  const violations = await axe(page);
  assert.deepEqual(violations, [], 'the analysis page with its correction forms is accessible');

  // Dismiss the false "sheep" with a reason, by keyboard; remembered for the room.
  await hydrated(page);
  const sheep = page.locator('tr[data-object="sheep-1"]');
  await sheep.getByLabel('Why sheep-1 is wrong').fill('it is the horse, not a sheep');
  await sheep.getByLabel('Why sheep-1 is wrong').press('Enter');
  id = await newVersion(page, id);
  assert.equal(await page.locator('tr[data-object="sheep-1"]').count(), 0, 'gone from the new version');
  assert.match(await page.locator('ul.dismissed').innerText(), /sheep-1 \(sheep\): it is the horse, not a sheep — by user:carol/);
  assert.match(await page.locator('section.changes').innerText(), /sheep-1 \(sheep\) dismissed: it is the horse, not a sheep/);

  // Set the person's posture to lying: a High risk, an alert and a plan that answers it.
  const person = page.locator('tr[data-object="person-1"]');
  await person.getByLabel('Posture of person-1', { exact: true }).selectOption('lying');
  await person.getByRole('button', { name: 'Set posture' }).focus();
  await page.keyboard.press('Enter');
  id = await newVersion(page, id);
  assert.match(await risks(page).first().innerText(), /High[\s\S]*The user is lying on the floor and may have fallen/);
  assert.match(await page.locator('section.changes').innerText(), /new High risk safety:user/);
  const plan = page.locator('section[aria-labelledby="plan-title"]');
  assert.match(await plan.innerText(), /request_human[\s\S]*Answers: safety:user/);
  assert.match(await plan.innerText(), /alert[\s\S]*Answers: safety:user/);

  // Draw a cable with the mouse on the photo, below the person's feet.
  await hydrated(page);
  const svg = page.locator('figure.overlay svg');
  await svg.scrollIntoViewIfNeeded();
  const bb = await svg.boundingBox();
  const at = (x, y) => [bb.x + (x / 640) * bb.width, bb.y + (y / 424) * bb.height];
  await page.mouse.move(...at(200, 398));
  await page.mouse.down();
  await page.mouse.move(...at(260, 404), { steps: 4 });
  await page.mouse.move(...at(330, 412), { steps: 4 });
  await page.mouse.up();
  const x0 = Number(await page.locator('#add-x0').inputValue());
  const y1 = Number(await page.locator('#add-y1').inputValue());
  assert.ok(Math.abs(x0 - 200) <= 3 && Math.abs(y1 - 412) <= 3, `the drawn box fills the form: ${x0}, ${y1}`);
  assert.equal(await page.locator('.ov-marks rect.drawn').count(), 1, 'the box is drawn on the photo');
  await page.getByLabel('What it is').selectOption('cable');
  await page.getByRole('button', { name: 'Add the hazard' }).click();
  id = await newVersion(page, id);

  // Place the person by keyboard through the fields, at their feet (once
  // the new version's page answers to input, as a person would wait for).
  await hydrated(page);
  await page.locator('#place-what').selectOption('person');
  await page.locator('#place-x').focus();
  await page.keyboard.type('231');
  await page.keyboard.press('Tab');
  await page.keyboard.type('380');
  await page.keyboard.press('Enter');
  id = await newVersion(page, id);
  const trip = risks(page).filter({ hasText: /Trip hazard/ });
  assert.equal(await trip.count(), 1, 'one ranked trip risk');
  assert.match(await trip.innerText(), /trip_hazard[\s\S]*\d\.\d m from the person/);
  assert.equal(await page.locator('.ov-path polyline').count(), 1, 'the planned path is drawn');

  // Answer "stairs: yes": a stairs risk for the person's profile.
  await page.locator('ul.unchecked li[data-family="stairs"]').getByRole('button', { name: 'Yes, there is' }).click();
  id = await newVersion(page, id);
  assert.match(await risks(page).filter({ hasText: /Stairs in the room/ }).innerText(), /Medium[\s\S]*stairs in the room, and the person's mobility is standing/);
  assert.equal(await page.locator('ul.unchecked li[data-family="stairs"]').count(), 0, 'stairs are answered now');
  await page.screenshot({ path: join(artifacts, 'corrected-analysis.png'), fullPage: true });

  // A second photo of the same room: the dismissal, the cable and the stairs come from the room.
  const second = await upload(page, join(photos, 'person.jpg'), 'hall (4 facts)');
  assert.ok(second > id);
  assert.equal(await page.locator('tr[data-object="sheep-1"]').count(), 0, 'the room dismissed the sheep');
  assert.match(await page.locator('ul.dismissed').innerText(), /it is the horse, not a sheep — by user:carol, from the room/);
  const changes = await page.locator('section.changes').innerText();
  assert.match(changes, /from room "hall" \(fact \d+\): sheep-1 \(sheep\) dismissed/);
  assert.match(changes, /from room "hall" \(fact \d+\): cable-c1 \(cable\) added/);
  assert.match(await page.locator('section[aria-labelledby="risks-title"]').innerText(), /Stairs in the room/);
  // The home page lists the room with its latest analysis and what is still unchecked.
  await page.goto(`${server.url}/`);
  const room = page.locator('ul.rooms li', { hasText: 'hall' });
  assert.match(await room.innerText(), new RegExp(`hall — 4 facts kept\\. Latest analysis ${second}: \\d+ unresolved; not checked: .*passages and doorways`));
  assert.match(await page.locator('ul.alerts').innerText(), /High risk safety:user/);
  // The room's facts are listed on its analyses, and one can be removed.
  await page.goto(`${server.url}/analyses/${second}`);
  const facts = page.locator('section.room ul.facts > li');
  assert.equal(await facts.count(), 4);
  await facts.filter({ hasText: 'stairs and steps: yes, present' }).getByRole('button', { name: /Remove/ }).click();
  await page.getByText("The room's fact was removed").waitFor();
  assert.equal(await page.locator('section.room ul.facts > li').count(), 3);

  // Erasing the room, by keyboard: the form counts what goes, and waits
  // for the room's alerts to be resolved.
  await page.goto(`${server.url}/`);
  await hydrated(page);
  const hall = page.locator('ul.rooms li', { hasText: 'hall' });
  await hall.locator('summary', { hasText: 'Erase hall' }).focus();
  await page.keyboard.press('Enter');
  const says = await hall.locator('details.erase-room').innerText();
  assert.match(says, /2 analyses \(every version[\s\S]*3 standing facts[\s\S]*not resolved/);
  assert.deepEqual(await axe(page), [], 'axe on / with the erase form open');
  const erase = async () => {
    await hall.getByLabel(/I understand: erase hall/).focus();
    await page.keyboard.press('Space');
    await hall.getByRole('button', { name: 'Erase hall' }).focus();
    await page.keyboard.press('Enter');
  };
  await erase();
  await page.waitForURL(/error=still_in_use/);
  await page.getByText(/Not erased: .*resolve the alert first/).waitFor();
  const resolved = await page.evaluate(async () => {
    const { csrf_token } = await (await fetch('/api/v1/auth/me')).json();
    const rooms = await (await fetch('/api/v1/rooms')).json();
    const room = rooms.find((r) => r.name === 'hall').id;
    const alerts = await (await fetch('/api/v1/alerts?active=true')).json();
    let n = 0;
    for (const a of alerts.filter((a) => a.room_id === room)) {
      const r = await fetch(`/api/v1/alerts/${a.id}/resolve`, {
        method: 'POST',
        headers: { 'content-type': 'application/json', 'x-csrf-token': csrf_token },
        body: JSON.stringify({ reason: 'seen to' }),
      });
      if (r.ok) n += 1;
    }
    return n;
  });
  assert.ok(resolved > 0, 'the hall had an open alert');
  await page.goto(`${server.url}/`);
  await hydrated(page);
  await hall.locator('summary', { hasText: 'Erase hall' }).focus();
  await page.keyboard.press('Enter');
  await erase();
  await page.waitForURL(/notice=room_erased/);
  await page.getByText(/Room erased with its analyses/).waitFor();
  assert.equal(await page.locator('ul.rooms li', { hasText: 'hall' }).count(), 0);
  const gone = await page.request.get(`${server.url}/api/v1/analyses/${second}`);
  assert.equal(gone.status(), 404);
  assert.deepEqual(errors, [], 'no script errors');
  await page.close();
});

test('without JavaScript the questions and corrections are plain forms', async () => {
  const ctx = await browser.newContext({ javaScriptEnabled: false });
  const page = await ctx.newPage();
  await signIn(page, server.url);
  await page.goto(`${server.url}/upload`);
  // A JPEG saved with a .png name and type: read by its content, and the page says so.
  await page.locator('#photos').setInputFiles({
    name: 'dog.png', mimeType: 'image/png', buffer: readFileSync(join(photos, 'dog.jpg')),
  });
  await page.getByRole('button', { name: 'Upload and analyse' }).click();
  await page.waitForURL(/\/analyses\/\d+/, { timeout: 60_000 });
  await page.getByText("A file's name or type did not match its content").waitFor();
  let id = idOf(page);
  // "No" to wet floors: answered, so no longer asked.
  await page.locator('ul.unchecked li[data-family="wet_floor"]').getByRole('button', { name: 'No, nothing like that' }).click();
  id = await newVersion(page, id);
  assert.equal(await page.locator('ul.unchecked li[data-family="wet_floor"]').count(), 0);
  assert.match(await page.locator('ul.checked li[data-family="wet_floor"]').innerText(), /answered by the caregiver/);
  // A point above the horizon is refused in fixed words, and the page stays.
  await page.locator('#place-x').fill('300');
  await page.locator('#place-y').fill('2');
  await page.getByRole('button', { name: 'Place it' }).click();
  await page.getByText('That point is not on the floor as the camera sees it').waitFor();
  assert.equal(idOf(page), id);
  await ctx.close();
});
