// The live plots (the last 10 s of the arm's clock) and the plan preview, with uPlot (loaded
// as the global `uPlot`).
const COLOURS = ['#e53935', '#fb8c00', '#fdd835', '#43a047', '#1e88e5', '#8e24aa'];
const WINDOW_S = 10;

function series(unit) {
  return [{ label: 't (s)' }, ...COLOURS.map((stroke, i) => ({
    label: `J${i + 1}`, stroke, width: 1.4,
    value: (u, v) => (v == null ? '-' : `${v.toFixed(3)} ${unit}`),
  }))];
}

function widthOf(el) { return Math.max(240, el.clientWidth || 300); }

/// A plot of six joint signals over a sliding window of arm time.
/// The data is kept from the first state; the uPlot chart is made at the first redraw (the
/// page draws its plots once the 3D view is up: building them costs the page's ready time).
export class LivePlot {
  constructor(el, unit) {
    this.el = el;
    this.unit = unit;
    this.t = [];
    this.values = COLOURS.map(() => []);
    this.plot = null;
  }

  push(tS, six) {
    if (this.t.length && tS < this.t[this.t.length - 1]) {
      // The arm's clock went back (a restarted control node): start over.
      this.t.length = 0;
      this.values.forEach((v) => { v.length = 0; });
    }
    this.t.push(tS);
    six.forEach((v, i) => this.values[i].push(v));
    let drop = 0;
    while (drop < this.t.length && this.t[drop] < tS - WINDOW_S) drop++;
    if (drop) {
      this.t.splice(0, drop);
      this.values.forEach((v) => v.splice(0, drop));
    }
  }

  redraw() {
    if (this.plot == null) {
      const el = this.el;
      this.plot = new uPlot({
        width: widthOf(el), height: 150, series: series(this.unit),
        scales: { x: { time: false } }, legend: { show: true },
      }, [this.t, ...this.values], el);
      new ResizeObserver(() => this.plot.setSize({ width: widthOf(el), height: 150 })).observe(el);
      return;
    }
    this.plot.setData([this.t, ...this.values]);
  }
}

/// The plan preview: joint angles (deg) over the path's time.
export class PlanPlot {
  constructor(el) {
    this.el = el;
    this.plot = null;
  }

  show(preview) {
    const data = [preview.t_s, ...COLOURS.map((_, j) => preview.q_rad.map((q) => (q[j] * 180) / Math.PI))];
    if (this.plot) this.plot.destroy();
    this.plot = new uPlot({
      width: widthOf(this.el), height: 220, series: series('deg'),
      scales: { x: { time: false } },
    }, data, this.el);
  }
}
