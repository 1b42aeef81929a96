// The sign-in page: posts the token once, the answer sets the session cookie. A token in the
// URL's fragment (#token=..., never sent to a server) signs in at once: the demo prints
// such a link.
"use strict";

async function signIn(token) {
  const box = document.getElementById("signin-error");
  box.hidden = true;
  const resp = await fetch("/dashboard/api/session", {
    method: "POST",
    headers: { "Content-Type": "application/json", Accept: "application/json" },
    credentials: "same-origin",
    body: JSON.stringify({ token }),
  });
  if (resp.ok) {
    location.replace("/dashboard/");
    return;
  }
  let detail = resp.statusText;
  try { detail = (await resp.json()).detail; } catch (_) { /* not JSON */ }
  box.textContent = `Sign-in refused (${resp.status}): ${typeof detail === "string" ? detail : JSON.stringify(detail)}`;
  box.hidden = false;
}

document.getElementById("signin").addEventListener("submit", (ev) => {
  ev.preventDefault();
  signIn(document.getElementById("token").value);
});

const fragment = new URLSearchParams(location.hash.slice(1));
if (fragment.get("token")) {
  const token = fragment.get("token");
  history.replaceState(null, "", location.pathname);
  signIn(token);
}
