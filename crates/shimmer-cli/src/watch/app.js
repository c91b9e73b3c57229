// The page of `shimmer watch`: the MJPEG stream plays in the <img> by itself; this script
// polls /state.json and shows the frame number, frames per second, latency and the tracks of
// the shown frame, each in the colour its box has in the picture.
'use strict';

// shimmer::viz::PALETTE, cycled by track id as track_colour does.
const PALETTE = ['#e6194b', '#3cb44b', '#ffe119', '#0082c8', '#f58230', '#911eb4', '#46f0f0', '#f032e6',
  '#d2f53c', '#fabed4'];
const colour = (id) => PALETTE[(id - 1) % PALETTE.length];
const POLL_MS = 250;

const $ = (id) => document.getElementById(id);
let last = null;
let failures = 0;
let frameChanges = 0; // how often the shown frame changed (the state advancing)

const fmt = (x, digits) => (x === null || x === undefined ? '–' : x.toFixed(digits));

function show(s) {
  if (s.frame !== null && (!last || last.frame !== s.frame)) frameChanges += 1;
  last = s;
  $('input-name').textContent = `${s.input} (${s.width}×${s.height})`;
  $('frame-number').textContent = s.frame === null ? '–' : String(s.frame);
  $('frames-read').textContent = s.total === null ? String(s.frames_read) : `${s.frames_read} of ${s.total}`;
  $('fps').textContent = s.finished ? `${fmt(s.fps_mean, 1)} (mean)` : fmt(s.fps, 1);
  $('latency').textContent = s.latency === null ? '–'
    : `${s.latency.frames} frame(s), ${fmt(s.latency.seconds, 2)} s`;
  $('tracks-kept').textContent = String(s.tracks_kept);
  const body = $('tracks').tBodies[0];
  body.replaceChildren(...s.tracks.map((t) => {
    const tr = document.createElement('tr');
    tr.dataset.id = String(t.id);
    const cells = [
      String(t.id),
      t.box.map((v) => v.toFixed(1)).join(', '),
      t.velocity.map((v) => v.toFixed(2)).join(', ') + (t.matched ? '' : ' (coasting)'),
    ];
    cells.forEach((text, i) => {
      const td = document.createElement('td');
      td.textContent = text;
      if (i === 0) {
        td.className = 'id';
        td.style.color = colour(t.id);
      }
      tr.append(td);
    });
    return tr;
  }));
  $('no-tracks').hidden = s.tracks.length > 0;
  const state = s.error ? 'error' : s.finished ? 'finished' : 'running';
  $('status').dataset.state = state;
  $('status').textContent = s.error ? 'stopped by an error' : s.finished ? 'input ended' : 'running';
  $('error').hidden = !s.error;
  $('error').textContent = s.error || '';
  document.body.dataset.frame = s.frame === null ? '' : String(s.frame);
  document.body.dataset.state = state;
}

async function poll() {
  try {
    const r = await fetch('/state.json', { cache: 'no-store' });
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    show(await r.json());
    failures = 0;
  } catch (e) {
    failures += 1;
    if (failures >= 3) {
      $('status').dataset.state = 'lost';
      $('status').textContent = 'the server has stopped';
      document.body.dataset.state = 'lost';
      return;
    }
  }
  if (last && (last.finished || last.error)) return; // nothing more will change
  setTimeout(poll, POLL_MS);
}

const img = $('frame');
let framesShown = 0;
img.addEventListener('load', () => {
  framesShown += 1;
  img.dataset.loaded = '1';
  document.body.dataset.framesShown = String(framesShown);
});

window.shimmerWatch = { state: () => last, framesShown: () => framesShown, frameChanges: () => frameChanges };
poll();
