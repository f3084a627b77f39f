// The page's address follows the design (cb_obj: the hidden url Div).
try { window.history.replaceState(null, '', window.location.pathname + '?' + cb_obj.text); } catch (e) {}
