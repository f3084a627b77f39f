// s-plane Pan: drag the picked pole (a pair's conjugate follows, a real pole stays real); at most every
// 150 ms the poles go to the server (args: src, fig).
const g = window._ripjax_drag;
if (!g) { return; }
const d = src.data, i = g.i;
function snap(v) { const q = Math.abs(v) >= 10 ? 10 : 100; return Math.round(v * q) / q; }
const x = snap(Math.max(-1000, Math.min(1000, cb_obj.x)));
if (d.kind[i] === 'real') {
  d.x[i] = x; d.y[i] = 0;
} else {
  const j = d.partner[i];
  let y = snap(Math.max(-1000, Math.min(1000, cb_obj.y)));
  if (Math.abs(y) < 0.01) { y = (y < 0 ? -0.01 : 0.01); }
  d.x[i] = x; d.y[i] = y; d.x[j] = x; d.y[j] = -y;
}
relabel(d);
src.change.emit();
const now = Date.now();
if (now - g.last > 150) {
  g.last = now;
  window._ripjax_seq = (window._ripjax_seq || 0) + 1;
  const s = window._ripjax_seq;
  src.data = Object.assign({}, d, {x: d.x.slice(), y: d.y.slice(), label: d.label.slice(), seq: [s, s, s, s],
                                   dragging: [1, 1, 1, 1]});
}
