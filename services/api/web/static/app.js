// Job progress on the fragment page: every element with data-poll="<JSON URL>" whose
// data-status is not final is polled once a second; its <progress>, status and detail text are
// updated, and the page reloads once a job reaches a final state (so figures and statistics
// appear). No framework, no network access beyond this server's JSON API.
"use strict";

(function () {
  const POLL_MS = 1000;

  function detailOf(body) {
    if (body.n_requested !== undefined) {
      return body.n_done + "/" + body.n_requested + " members";
    }
    if (body.chunks_total !== undefined) {
      return body.chunks_done + "/" + body.chunks_total + " chunks";
    }
    return "";
  }

  function watch(el) {
    const url = el.getAttribute("data-poll");
    const finals = (el.getAttribute("data-final") || "").split(" ");
    if (finals.indexOf(el.getAttribute("data-status")) >= 0) {
      return;
    }
    const bar = el.querySelector("progress");
    const status = el.querySelector("[data-field=status]");
    const detail = el.querySelector("[data-field=detail]");
    async function tick() {
      let body;
      try {
        const r = await fetch(url, { headers: { Accept: "application/json" } });
        if (!r.ok) {
          detail.textContent = "cannot read progress (HTTP " + r.status + ")";
          return;
        }
        body = await r.json();
      } catch (err) {
        detail.textContent = "cannot reach the server; retrying";
        setTimeout(tick, POLL_MS * 5);
        return;
      }
      if (bar && typeof body.progress === "number") {
        bar.value = body.progress;
        bar.textContent = Math.round(body.progress * 100) + "%";
      }
      if (status) {
        status.textContent = body.status;
        status.className = "status status-" + body.status;
      }
      if (detail) {
        detail.textContent = detailOf(body);
      }
      el.setAttribute("data-status", body.status);
      if (finals.indexOf(body.status) >= 0) {
        window.location.reload();
        return;
      }
      setTimeout(tick, POLL_MS);
    }
    setTimeout(tick, POLL_MS);
  }

  document.addEventListener("DOMContentLoaded", function () {
    document.querySelectorAll("[data-poll]").forEach(watch);
  });
})();
