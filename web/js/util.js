// Small helpers of every view: the element lookup, the toast, number and
// action formatting, and what the page keeps in localStorage.

export const ACTIONS = ["left", "right", "front", "back"];
export const ARROWS = ["←", "→", "↑", "↓"];
export const $ = (id) => document.getElementById(id);

export function toast(text) {
  const t = $("toast");
  t.textContent = text;
  t.classList.add("show");
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => t.classList.remove("show"), 4000);
}

// Takes a toast down at once: what it said no longer holds (the trial it
// was about has started, the page moved on).
export function dropToast() {
  clearTimeout(toast.timer);
  $("toast").classList.remove("show");
}

export const store = {
  operator() { return localStorage.getItem("tandem.operator") || ""; },
  setOperator(name) { localStorage.setItem("tandem.operator", name); },
  tokens() { try { return JSON.parse(localStorage.getItem("tandem.tokens") || "{}"); } catch { return {}; } },
  token(id) { return this.tokens()[id]; },
  setToken(id, token) { const t = this.tokens(); t[id] = token; localStorage.setItem("tandem.tokens", JSON.stringify(t)); },
  options() { try { return JSON.parse(localStorage.getItem("tandem.options") || "{}"); } catch { return {}; } },
  setOptions(values) { localStorage.setItem("tandem.options", JSON.stringify(values)); },
  dropToken(id) { const t = this.tokens(); delete t[id]; localStorage.setItem("tandem.tokens", JSON.stringify(t)); },
};

export const actionName = (a) => (a === null || a === undefined || a < 0) ? "none" : `${ARROWS[a]} ${ACTIONS[a]}`;
export const fmt = (x, d = 1) => (x === null || x === undefined) ? "—" : Number(x).toFixed(d);
export const shortId = (id) => id.length > 12 ? id.slice(0, 8) + "…" + id.slice(-4) : id;

// Replaces the rows of table `id` with one per item, filled by `row(tr, item)`.
export function fillTable(id, items, row) {
  const body = $(id).tBodies[0];
  body.innerHTML = "";
  for (const item of items) row(body.insertRow(), item);
}
