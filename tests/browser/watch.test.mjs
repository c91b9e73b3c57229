// End-to-end test of `shimmer watch` in a real browser (Debian's chromium, driven by
// playwright-core): the page plays the MJPEG stream of annotated frames, its state advances,
// and on a simulated clip with one moving object the page lists the track that detect finds.
//
//   cd tests/browser && npm ci && node --test watch.test.mjs
//
// Environment: SHIMMER_BIN (the binary; default: build and use target/debug/shimmer),
// CHROMIUM (default /usr/bin/chromium).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');

function shimmerBin() {
  if (process.env.SHIMMER_BIN) return path.resolve(process.env.SHIMMER_BIN);
  const r = spawnSync('cargo', ['build', '-q', '-p', 'shimmer-cli'], { cwd: root, stdio: 'inherit' });
  assert.equal(r.status, 0, 'cargo build -p shimmer-cli failed');
  return path.join(root, 'target/debug/shimmer');
}

// Windows of 8 fields: results become final several times during the 30-frame clip.
const PIPELINE = ['--window', '8', '--overlap', '2'];

// Starts `shimmer watch` and resolves with {child, url, exited} once it prints its URL.
function startWatch(bin, args) {
  return new Promise((resolve, reject) => {
    const child = spawn(bin, ['watch', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    let err = '';
    const exited = new Promise((res) => child.on('exit', (code) => res(code)));
    const timer = setTimeout(() => reject(new Error(`no URL after 20 s; stderr: ${err}`)), 20000);
    child.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/^(http:\/\/127\.0\.0\.1:\d+\/)$/m);
      if (m) {
        clearTimeout(timer);
        resolve({ child, url: m[1], exited, stderr: () => err });
      }
    });
    child.stderr.on('data', (d) => { err += d; });
    child.on('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`shimmer watch exited with ${code}: ${err}`));
    });
  });
}

test('frames arrive in the page and the track boxes appear', { timeout: 180000 }, async () => {
  const bin = shimmerBin();
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'shimmer-watch-e2e-'));
  const sim = path.join(dir, 'sim');
  let r = spawnSync(bin, ['simulate', 'scene', '--preset', 'tiny', '--frames', '30', '-q', '--out', sim],
    { stdio: 'inherit' });
  assert.equal(r.status, 0, 'shimmer simulate scene --preset tiny failed');
  const frames = path.join(sim, 'frames');
  // What detect finds on the same clip, with the same flags.
  const det = path.join(dir, 'det');
  r = spawnSync(bin, ['detect', frames, ...PIPELINE, '--no-report', '-q', '--out', det], { stdio: 'inherit' });
  assert.equal(r.status, 0, 'shimmer detect failed');
  const rows = fs.readFileSync(path.join(det, 'tracks.txt'), 'utf8').trim().split('\n').map((l) => l.split(',').map(Number));
  const detIds = [...new Set(rows.map((q) => q[1]))].sort((a, b) => a - b);
  const lastIds = rows.filter((q) => q[0] === 29).map((q) => q[1]).sort((a, b) => a - b);
  assert.ok(lastIds.length >= 1, 'detect tracks the object on the last field\'s frame');

  // --wait: reading starts when the page is asked for; --rate 15: the clip takes 2 s or
  // more, so the page sees several results; --exit-when-done: the server stops once the
  // page has had the final state and the stream its last frame.
  const server = await startWatch(bin, [frames, ...PIPELINE, '--rate', '15', '--wait', '--exit-when-done', '-q']);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--no-sandbox'],
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
    const pageErrors = [];
    page.on('pageerror', (e) => pageErrors.push(String(e)));
    await page.goto(server.url);
    // Frames arrive: the <img> has decoded a part of the stream, at the clip's size.
    await page.waitForFunction(() => document.getElementById('frame').dataset.loaded === '1', null,
      { timeout: 60000 });
    assert.equal(await page.$eval('#frame', (img) => img.naturalWidth), 96);
    await page.waitForFunction(() => document.body.dataset.state === 'finished', null, { timeout: 120000 });
    const st = await page.evaluate(() => window.shimmerWatch.state());
    assert.equal(st.frame, 29, 'the last field\'s frame is shown at the end');
    assert.equal(st.tracks_kept, detIds.length);
    // The state advanced while the page watched: results come every 6 fields, so the
    // shown frame changed at least twice (5 results over 2 s, polled every 250 ms).
    assert.ok(await page.evaluate(() => window.shimmerWatch.frameChanges()) >= 2);
    // The track boxes appear: the page lists the tracks of the shown frame, detect's.
    const listed = await page.$$eval('#tracks tbody tr[data-id]', (trs) => trs.map((t) => Number(t.dataset.id)));
    assert.ok(listed.length >= 1, 'at least one track listed');
    assert.deepEqual(listed, lastIds);
    assert.equal(await page.textContent('#tracks-kept'), String(detIds.length));
    // The server stops by itself, and the last frame stays on the page.
    assert.equal(await server.exited, 0, server.stderr());
    const img = await page.$eval('#frame', (i) => [i.complete, i.naturalWidth, getComputedStyle(i).display !== 'none']);
    assert.deepEqual(img, [true, 96, true]);
    assert.deepEqual(pageErrors, []);
  } finally {
    await browser.close();
    server.child.kill('SIGINT');
    fs.rmSync(dir, { recursive: true, force: true });
  }
});
