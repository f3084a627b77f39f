// s-plane PanEnd: send the final poles (args: src, fig).
const g = window._ripjax_drag;
window._ripjax_drag = null;
if (!g) { return; }
const d = src.data;
window._ripjax_seq = (window._ripjax_seq || 0) + 1;
const s = window._ripjax_seq;
src.data = Object.assign({}, d, {x: d.x.slice(), y: d.y.slice(), label: d.label.slice(), seq: [s, s, s, s],
                                 dragging: [0, 0, 0, 0]});
