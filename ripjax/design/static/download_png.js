// Download the PNG the server drew (cb_obj: the hidden png Div holding a data: URL).
if (!cb_obj.text) { return; }
const a = document.createElement('a');
a.href = cb_obj.text; a.download = 'ripjax_design.png';
document.body.appendChild(a); a.click(); document.body.removeChild(a);
