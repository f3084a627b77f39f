// s-plane PanStart: pick the pole under the pointer (args: src, fig).
const i = nearest(src, fig, cb_obj.x, cb_obj.y);
window._ripjax_drag = i >= 0 ? {i: i, last: 0} : null;
if (i >= 0) { src.selected.indices = [i]; }
