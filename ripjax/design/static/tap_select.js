// s-plane Tap: select the pole under the pointer (args: src, fig).
const i = nearest(src, fig, cb_obj.x, cb_obj.y);
src.selected.indices = i >= 0 ? [i] : [];
