// The keyboard's place on the page. A control that has the focus and then goes (a job's cancel
// button when the job ends, a library row rebuilt, "to the end" disabled when the trial is
// over, "zoom out" hidden) would leave the focus on the page itself, and the next Tab would
// start again from the top. After each render the focus goes back to the same control drawn
// anew (the same id, or the same button of the same row), else to the control that now stands
// where it stood in its panel, else to the panel.

const FOCUSABLE = "button, input, select, textarea, a[href], [tabindex]";

let last = null;   // {el, selector, panel, index}: the element that had the focus last

function rowSelector(el) {
  if (el.id) return `#${CSS.escape(el.id)}`;
  const row = el.closest("[data-job], [data-name]");
  const cls = el.classList[0];
  if (!row || !cls) return null;
  const attr = row.dataset.job !== undefined ? "data-job" : "data-name";
  return `[${attr}="${CSS.escape(row.getAttribute(attr))}"] .${CSS.escape(cls)}`;
}

function usable(el) {
  return el && el.isConnected && !el.disabled && !el.closest("[hidden], fieldset[disabled]")
    && el.tabIndex >= 0 && el.getClientRects().length > 0;
}

function focusables(panel) {
  return Array.from(panel.querySelectorAll(FOCUSABLE));
}

document.addEventListener("focusin", (ev) => {
  const el = ev.target;
  if (!(el instanceof HTMLElement) || el === document.body) return;
  const panel = el.closest(".panel, header");
  last = {el, selector: rowSelector(el), panel,
          index: panel ? focusables(panel).indexOf(el) : -1};
});

export function keepFocus() {
  const a = document.activeElement;
  if (!last || (a && a !== document.body && (usable(a) || a.matches(".panel, header")))) return;
  if (a !== document.body && a !== last.el) return;  // the focus is elsewhere, on purpose
  let next = last.selector ? document.querySelector(last.selector) : null;
  if (!usable(next) && last.panel && last.panel.isConnected) {
    const all = focusables(last.panel);
    next = all.slice(Math.max(last.index, 0)).find(usable) || all.reverse().find(usable);
    if (!next) {
      last.panel.tabIndex = -1;  // focusable by script only: Tab goes on from here
      next = last.panel;
    }
  }
  if (next && next !== a) next.focus({preventScroll: true});
}
