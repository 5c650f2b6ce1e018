// The explorer's JavaScript (pendjax.explore, shipped as package data): digest, margin
// formatting, the map readout, node display and the test hooks. It indexes arrays only; every
// value it shows was computed in Python (pendjax/explore/nodes.py).
const EQ_KINDS = ["stable", "saddle", "unstable"]
function pjx_digest(src) {
  // FNV-1a (32 bit) over the display codes of the shown map, beta_r-major ([i, j] order)
  const img = src.data.image[0], nr = img.shape[0], nb = img.shape[1]
  let h = 0x811c9dc5
  for (let i = 0; i < nb; i++)
    for (let j = 0; j < nr; j++)
      h = Math.imul(h ^ img[j * nb + i], 0x01000193) >>> 0
  return nb + "x" + nr + ":" + h.toString(16).padStart(8, "0")
}
function pjx_margin(m) {
  if (Number.isFinite(m)) return (m >= 0 ? "+" : "") + m.toPrecision(4)
  return Number.isNaN(m) ? "NaN" : (m > 0 ? "+inf" : "-inf")
}
function pjx_pick(v, x, y) {
  // the readout of the shown grid point nearest (x, y): its map label and, where the map has
  // one, the classifier's label, margin, its error bound and whether it is confident, all read
  // from v.map's columns
  const b = v.beta, r = v.r, nb = b.length, nr = r.length
  const i = Math.round((x - b[0]) / (b[1] - b[0])), j = Math.round((y - r[0]) / (r[1] - r[0]))
  if (!(i >= 0 && i < nb && j >= 0 && j < nr)) return
  const d = v.map.data, code = d.image[0][j * nb + i]
  let text = "β_r = " + b[i].toPrecision(4) + " rad, r = " + r[j].toPrecision(4) + " rad/s, grid point [" +
             (i * v.k) + ", " + (j * v.k) + "]: map " + v.display[code]
  if (d.c_label[0].length > 0) {
    const c = i * nr + j
    text += "; classifier " + v.names[d.c_label[0][c]] + ", margin " + pjx_margin(d.c_margin[0][c]) +
            " rad/s, error " + pjx_margin(d.c_error[0][c]).replace("+", "±") + " rad/s, " +
            (d.c_confident[0][c] ? "confident" : "flagged")
  }
  v.readout.text = text
}
function pjx_show(s) {
  // the page: show the node the sliders point at
  let n = 0
  for (let q = 0; q < s.sliders.length; q++) n += Math.round(s.sliders[q].value) * s.strides[q]
  pjx_node(s, n)
}
function pjx_node(s, n) {
  // copy the columns of node n from the store into the shown sources (the page: on a slider
  // move; the live app: when the server puts a new node into its one-row store)
  const st = s.store.data
  s.view.map.data = {...s.view.map.data, image: [st.image[n]], state: [st.state[n]],
                     c_label: [st.c_label[n]], c_margin: [st.c_margin[n]],
                     c_error: [st.c_error[n]], c_confident: [st.c_confident[n]]}
  s.env.data = {...s.env.data, r_lo: st.r_lo[n], r_hi: st.r_hi[n]}
  if (s.hull) s.hull.data = {x: st.hull_x[n], y: st.hull_y[n]}
  if (s.bg) s.bg.data = {x: st.bg_x[n], y: st.bg_y[n]}
  if (s.sens) {
    const d = {...s.sens.data}
    st.d_r_hi[n].forEach((v, k) => { d["d_" + k] = v })
    s.sens.data = d
  }
  for (let q = 0; q < 3; q++)
    s.eqs[q].data = {x: st["eq_x_" + EQ_KINDS[q]][n], y: st["eq_y_" + EQ_KINDS[q]][n]}
  s.summary.text = st.readout[n]
  for (const a of s.along) {
    const line = {...a.line.data, area: st["along_area_" + a.dim][n]}
    if (a.has_dc) line.delta_c = st["along_dc_" + a.dim][n]
    a.line.data = line
    const at = Math.round(s.sliders[a.q].value)
    a.mark.data = {x: [a.line.data.x[at]], y: [line.area[at]]}
    for (let q = 0; q < a.spans.length; q++) a.spans[q].location = st.delta_c[n][q]
  }
}
function pjx_api(views, current) {
  // window.pendjaxExplorer: the hooks of the browser tests (and of anyone scripting the page)
  window.pendjaxExplorer = {
    digest: (name) => pjx_digest(views[name ?? current()].map),
    state: (name) => views[name ?? current()].map.data.state[0],
    readout: (name) => views[name ?? current()].readout.text,
    sweep: () => current(),
  }
}
