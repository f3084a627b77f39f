// Download K and the poles as JSON (args: exp).
const blob = new Blob([exp.text], {type: 'application/json'});
const a = document.createElement('a');
a.href = URL.createObjectURL(blob); a.download = 'ripjax_design.json';
document.body.appendChild(a); a.click(); document.body.removeChild(a);
