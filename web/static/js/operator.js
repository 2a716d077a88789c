// The operator's login: the admin token once, then a SameSite=Strict cookie (server/access.py).

import { api } from "./api.js";

const state = document.getElementById("operator-state");
const form = document.getElementById("login");
const logout = document.getElementById("logout");
const error = document.getElementById("login-error");

function show(s) {
  if (!s.required) state.textContent = "This server needs no login (no admin token): everyone may run matches.";
  else if (s.operator) state.textContent = "Logged in as the operator.";
  else state.textContent = "Not logged in: matches, seats and study data need the admin token.";
  state.dataset.operator = String(s.operator);
  form.hidden = !s.required || s.operator;
  logout.hidden = !s.required || !s.operator;
}

function fail(e) {
  error.textContent = e.message;
  error.hidden = false;
}

form.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  error.hidden = true;
  try {
    show(await api.login(form.elements.token.value));
    form.reset();
    const back = new URLSearchParams(location.search).get("next");
    if (back && back.startsWith("/") && !back.startsWith("//")) location.href = back;
  } catch (e) {
    fail(e);
  }
});

logout.addEventListener("click", async () => {
  try {
    show(await api.logout());
  } catch (e) {
    fail(e);
  }
});

api.operator().then(show, fail);
