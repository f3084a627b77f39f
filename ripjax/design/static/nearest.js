// Shared by the s-plane's callbacks (prepended to each): the pole nearest a click, labels.
function nearest(src, fig, x, y) {
  const xr = fig.x_range, yr = fig.y_range;
  const kx = fig.inner_width / (xr.end - xr.start), ky = fig.inner_height / (yr.end - yr.start);
  let best = -1, bd = 1e9;
  for (let i = 0; i < src.data.x.length; i++) {
    const d = Math.hypot((src.data.x[i] - x) * kx, (src.data.y[i] - y) * ky);
    if (d < bd) { bd = d; best = i; }
  }
  return bd <= 22 ? best : -1;
}
function fmt(v) { return (Math.abs(v) >= 10 ? v.toFixed(1) : v.toFixed(2)); }
function relabel(d) {
  for (let i = 0; i < d.x.length; i++) {
    const im = d.y[i];
    d.label[i] = d.kind[i] === 'real' ? fmt(d.x[i]) : fmt(d.x[i]) + (im >= 0 ? ' + ' : ' − ') + fmt(Math.abs(im)) + 'j';
  }
}
