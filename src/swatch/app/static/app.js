// swatch app: the page's logic. Talks only to the server that served it (same origin).
"use strict";
(() => {
  // swatch.regions.PALETTE: exemplar k paints (and is read back from) colour k.
  const PALETTE = [[230, 25, 75], [60, 180, 75], [0, 130, 200], [255, 225, 25], [245, 130, 48],
    [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
    [0, 128, 128], [170, 110, 40]];
  const $ = (id) => document.getElementById(id);
  const state = { sid: null, doc: null, brush: 0, painted: false, polling: null, run: null };
  const paint = $("paint");
  const ctx = paint.getContext("2d", { willReadFrequently: true });

  function showError(text) { $("error").textContent = text || ""; }

  async function api(path, options = {}) {
    const res = await fetch(`/api/s/${state.sid}/${path}`, options);
    const doc = await res.json().catch(() => ({ error: `HTTP ${res.status}` }));
    if (!res.ok) throw new Error(doc.error || `HTTP ${res.status}`);
    return doc;
  }

  async function workspace() {
    // window.name lives as long as the tab (reloads included): two tabs, two workspaces.
    let sid = window.name.startsWith("swatch:") ? window.name.slice(7) : null;
    if (sid) {
      const res = await fetch(`/api/s/${sid}/state`);
      if (res.ok) { state.sid = sid; return res.json(); }
    }
    const made = await (await fetch("/api/workspace", { method: "POST" })).json();
    window.name = `swatch:${made.id}`;
    state.sid = made.id;
    return (await fetch(`/api/s/${made.id}/state`)).json();
  }

  // ------------------------------------------------------------------ uploads
  async function upload(kind, file) {
    showError("");
    const q = `kind=${kind}&name=${encodeURIComponent(file.name)}`;
    try {
      render(await api(`upload?${q}`, { method: "POST", body: file }));
    } catch (e) { showError(`${file.name}: ${e.message}`); }
  }

  function dropZone(zone, input, kind) {
    zone.addEventListener("dragover", (e) => { e.preventDefault(); zone.classList.add("over"); });
    zone.addEventListener("dragleave", () => zone.classList.remove("over"));
    zone.addEventListener("drop", async (e) => {
      e.preventDefault();
      zone.classList.remove("over");
      const files = [...e.dataTransfer.files];
      for (const f of kind === "photo" ? files.slice(0, 1) : files) await upload(kind, f);
    });
    input.addEventListener("change", async () => {
      for (const f of input.files) await upload(kind, f);
      input.value = "";
    });
  }

  // ------------------------------------------------------------------ painting
  function setPhoto(photo) {
    if (!photo) return;
    $("stage").style.setProperty("--w", `${photo.width}px`);
    if (paint.width !== photo.width || paint.height !== photo.height) {
      paint.width = photo.width; paint.height = photo.height;
      state.painted = false;
    }
    const img = $("photo");
    if (photo.url && img.dataset.src !== photo.url) {
      img.dataset.src = photo.url;
      img.src = `${photo.url}?t=${Date.now()}`;
    } else if (!photo.url) {  // no browser preview (EXR): a gray box of the photo's shape
      img.removeAttribute("src");
      img.style.aspectRatio = `${photo.width} / ${photo.height}`;
      img.style.background = "#333";
    }
    $("photo-info").textContent = photo.ok ? `${photo.name}: ${photo.width}×${photo.height}` : photo.error;
    $("stage-hint").textContent = "Paint with the brushes on the left.";
  }

  function brushes(exemplars) {
    const box = $("brushes");
    box.textContent = "";
    const items = [...exemplars.map((e, i) => ({ label: `${i + 1} · ${e.name}`, i })), { label: "Eraser (swatch decides)", i: -1 }];
    for (const { label, i } of items) {
      const b = document.createElement("button");
      b.type = "button"; b.className = "brush"; b.dataset.brush = String(i);
      const chip = document.createElement("span");
      chip.className = "chip";
      chip.style.background = i < 0 ? "#000" : `rgb(${PALETTE[i % PALETTE.length].join(",")})`;
      b.append(chip, label);
      b.addEventListener("click", () => { state.brush = i; markBrush(); });
      box.append(b);
    }
    if (state.brush >= exemplars.length) state.brush = 0;
    markBrush();
  }

  function markBrush() {
    for (const b of document.querySelectorAll(".brush")) b.classList.toggle("active", +b.dataset.brush === state.brush);
  }

  function dab(e) {
    const r = paint.getBoundingClientRect();
    const x = (e.clientX - r.left) * paint.width / r.width;
    const y = (e.clientY - r.top) * paint.height / r.height;
    const size = +$("brush-size").value * paint.width / Math.max(1, r.width);
    if (state.brush < 0) {
      ctx.save(); ctx.globalCompositeOperation = "destination-out";
    } else {
      ctx.fillStyle = `rgb(${PALETTE[state.brush % PALETTE.length].join(",")})`;
    }
    ctx.beginPath(); ctx.arc(x, y, size / 2, 0, 2 * Math.PI); ctx.fill();
    if (state.brush < 0) ctx.restore();
    state.painted = true;
  }

  paint.addEventListener("pointerdown", (e) => { paint.setPointerCapture(e.pointerId); dab(e); });
  paint.addEventListener("pointermove", (e) => { if (e.buttons & 1) dab(e); });

  function drawImageOnPaint(src) {
    return new Promise((resolve, reject) => {
      const img = new Image();
      img.onload = () => {
        ctx.clearRect(0, 0, paint.width, paint.height);
        ctx.imageSmoothingEnabled = false;
        ctx.drawImage(img, 0, 0, paint.width, paint.height);
        // Black is "swatch decides": transparent on the canvas.
        const data = ctx.getImageData(0, 0, paint.width, paint.height);
        const px = data.data;
        for (let i = 0; i < px.length; i += 4) if (px[i] + px[i + 1] + px[i + 2] < 40) px[i + 3] = 0;
        ctx.putImageData(data, 0, 0);
        state.painted = true;
        resolve();
      };
      img.onerror = () => reject(new Error("cannot read that regions image"));
      img.src = src;
    });
  }

  // The painted canvas as a regions image: each pixel snapped to its brush colour, black where
  // nothing is painted (no anti-aliased in-between colours for the reader to guess at).
  function regionsBlob() {
    const data = ctx.getImageData(0, 0, paint.width, paint.height);
    const px = data.data;
    const used = PALETTE.slice(0, Math.max(1, (state.doc?.exemplars || []).length));
    let any = false;
    for (let i = 0; i < px.length; i += 4) {
      if (px[i + 3] < 128) { px[i] = px[i + 1] = px[i + 2] = 0; px[i + 3] = 255; continue; }
      let best = 0, dist = Infinity;
      used.forEach((c, k) => {
        const d = (px[i] - c[0]) ** 2 + (px[i + 1] - c[1]) ** 2 + (px[i + 2] - c[2]) ** 2;
        if (d < dist) { dist = d; best = k; }
      });
      [px[i], px[i + 1], px[i + 2]] = used[best]; px[i + 3] = 255; any = true;
    }
    if (!any) return Promise.resolve(null);
    const out = document.createElement("canvas");
    out.width = paint.width; out.height = paint.height;
    out.getContext("2d").putImageData(data, 0, 0);
    return new Promise((resolve) => out.toBlob(resolve, "image/png"));
  }

  // ------------------------------------------------------------------ runs
  async function run() {
    showError("");
    try {
      const blob = state.painted ? await regionsBlob() : null;
      if (blob) await api("upload?kind=regions&name=regions.png", { method: "POST", body: blob });
      const options = {
        method: $("method").value, seed: +$("seed").value, iterations: +$("iterations").value,
        size_m: $("size-m").value, regions: Boolean(blob),
      };
      await api("run", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(options) });
      poll();
    } catch (e) { showError(e.message); }
  }

  function poll() {
    clearTimeout(state.polling);
    state.polling = setTimeout(async () => {
      try {
        const doc = await api("state");
        render(doc);
        if (doc.job && doc.job.state === "running") poll();
      } catch (e) { showError(e.message); }
    }, 300);
  }

  function renderJob(job) {
    const running = Boolean(job && job.state === "running");
    $("run").disabled = running;
    $("cancel").disabled = !running;
    if (!job) return;
    $("progress").value = job.fraction || 0;
    const tasks = (job.tasks || []).map((t) => `${t.description} ${Math.round(t.completed)}${t.total ? "/" + t.total : ""}`).join(", ");
    $("status").textContent = `${job.kind}: ${job.state}${tasks ? " — " + tasks : ""} (${job.seconds} s)`;
    $("status").dataset.state = job.state;
    if (job.state === "failed") showError(job.error || "the run failed");
  }

  function renderResult(runs) {
    const last = runs.length ? runs[runs.length - 1] : null;
    const ready = Boolean(last && last.viewer);
    $("tab-result").disabled = !ready;
    $("export").disabled = !ready;
    $("regions-from-result").disabled = !(last && last.assignment);
    if (ready && state.run !== last.n) {
      state.run = last.n;
      $("viewer").src = last.viewer;
      $("overlay").value = "0";
      show("result");
    }
    state.last = last;
  }

  function render(doc) {
    state.doc = doc;
    setPhoto(doc.photo);
    brushes(doc.exemplars);
    $("info").textContent = doc.exemplars.map((e) => e.report).join("\n\n") || "(no exemplars yet)";
    if (doc.exemplars.length) $("info-details").open = true;
    const fmt = $("format");
    if (!fmt.options.length) for (const f of doc.formats) fmt.add(new Option(f === "gltf" ? "gltf (.glb)" : f, f));
    renderJob(doc.job);
    renderResult(doc.runs);
  }

  function show(which) {
    $("paint-view").hidden = which !== "paint";
    $("result-view").hidden = which !== "result";
    $("overlay-box").hidden = which !== "result";
    $("tab-paint").classList.toggle("active", which === "paint");
    $("tab-result").classList.toggle("active", which === "result");
  }

  async function exportResult() {
    showError("");
    $("export-status").textContent = "exporting…";
    $("export").disabled = true;
    try {
      const doc = await api("export", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ format: $("format").value }) });
      const a = document.createElement("a");
      a.href = doc.url; a.download = doc.name;
      document.body.append(a); a.click(); a.remove();
      $("export-status").textContent = `downloaded ${doc.name}`;
    } catch (e) {
      $("export-status").textContent = "";
      showError(e.message);
    } finally { $("export").disabled = false; }
  }

  // ------------------------------------------------------------------ wiring
  dropZone($("photo-drop"), $("photo-input"), "photo");
  dropZone($("exemplar-drop"), $("exemplar-input"), "exemplar");
  $("clear-exemplars").addEventListener("click", async () => render(await api("exemplars/clear", { method: "POST" })));
  $("clear-paint").addEventListener("click", () => { ctx.clearRect(0, 0, paint.width, paint.height); state.painted = false; });
  $("regions-input").addEventListener("change", async () => {
    const f = $("regions-input").files[0];
    if (f) await drawImageOnPaint(URL.createObjectURL(f)).catch((e) => showError(e.message));
    $("regions-input").value = "";
    show("paint");
  });
  $("regions-from-result").addEventListener("click", async () => {
    if (state.last && state.last.assignment) await drawImageOnPaint(`${state.last.assignment}?t=${Date.now()}`);
    show("paint");
  });
  $("method").addEventListener("change", () => { $("iterations-label").hidden = $("method").value !== "net"; });
  $("iterations-label").hidden = true;
  $("run").addEventListener("click", run);
  $("cancel").addEventListener("click", async () => render(await api("cancel", { method: "POST" })));
  $("export").addEventListener("click", exportResult);
  $("tab-paint").addEventListener("click", () => show("paint"));
  $("tab-result").addEventListener("click", () => show("result"));
  $("overlay").addEventListener("change", () => {
    const viewer = $("viewer").contentWindow.swatchViewer;
    if (viewer) viewer.setOverlay(+$("overlay").value);
  });

  window.swatchApp = { state, regionsBlob, ready: workspace().then((doc) => { render(doc); if (doc.job && doc.job.state === "running") poll(); }) };
})();
