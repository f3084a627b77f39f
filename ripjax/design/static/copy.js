// Copy the pole text to the clipboard (args: inp, note).
const text = inp.value;
function done(ok) { note.text = ok ? 'Copied: ' + text : 'Select the text above and copy it (the browser refused)'; }
function fallback() {
  const ta = document.createElement('textarea'); ta.value = text; document.body.appendChild(ta); ta.select();
  let ok = false; try { ok = document.execCommand('copy'); } catch (e) {}
  document.body.removeChild(ta); done(ok);
}
if (navigator.clipboard && window.isSecureContext) {
  navigator.clipboard.writeText(text).then(() => done(true), fallback);
} else { fallback(); }
