// The knot editor: the `puma plan` file's knots as rows (Cartesian: x y z in m and O A T in
// deg in the file's frame; joint: q1..q6 in rad), its frame and interpolation; to and from
// the file's JSON form, which the server turns into TOML and back with the planner's parser.
export class KnotEditor {
  constructor(tbody, frameSelect, interpolationSelect) {
    this.tbody = tbody;
    this.frameSelect = frameSelect;
    this.interpolationSelect = interpolationSelect;
    this.rows = [];
    // What the file had beyond the editor's fields (velocity rules, an explicit frame...).
    this.rest = {};
    this.frameObject = null;
  }

  setFile(file) {
    const { knots = [], frame, interpolation, ...rest } = file;
    this.rest = rest;
    this.frameObject = null;
    if (frame && frame.preset) {
      this.frameSelect.value = frame.preset;
    } else if (frame) {
      this.frameObject = frame;
    }
    if (interpolation) this.interpolationSelect.value = interpolation;
    this.rows = knots.map((k) => ({ ...k }));
    this.render();
  }

  add(kind) {
    const last = this.rows[this.rows.length - 1];
    const t = last ? last.t_s + 2 : 0;
    this.rows.push(kind === 'joint'
      ? { t_s: t, q_rad: [0, 0, 0, 0, 0, 0] }
      : { t_s: t, position_m: [0, 0, 0.878], oat_deg: [0, 90, 0] });
    this.render();
  }

  file() {
    const frame = this.frameObject || { preset: this.frameSelect.value };
    return { ...this.rest, frame, interpolation: this.interpolationSelect.value, knots: this.rows.map((k) => ({ ...k })) };
  }

  highlight(index) {
    [...this.tbody.children].forEach((tr, i) => tr.classList.toggle('failing', i === index));
  }

  render() {
    this.tbody.textContent = '';
    this.rows.forEach((k, i) => {
      const tr = document.createElement('tr');
      const cell = (child) => { const td = document.createElement('td'); if (child) td.append(child); tr.append(td); return td; };
      cell(document.createTextNode(String(i)));
      const joint = Array.isArray(k.q_rad);
      cell(document.createTextNode(joint ? 'joint' : 'Cartesian'));
      const number = (value, onChange, step) => {
        const input = document.createElement('input');
        input.type = 'number';
        input.step = step;
        input.value = value;
        input.addEventListener('change', () => onChange(Number(input.value)));
        return input;
      };
      cell(number(k.t_s, (v) => { k.t_s = v; }, 0.1)).className = 'knot-t';
      const values = joint ? k.q_rad : [...k.position_m, ...k.oat_deg];
      values.forEach((v, j) => {
        cell(number(v, (x) => {
          if (joint) k.q_rad[j] = x;
          else if (j < 3) k.position_m[j] = x;
          else k.oat_deg[j - 3] = x;
        }, joint ? 0.01 : (j < 3 ? 0.01 : 1)));
      });
      const remove = document.createElement('button');
      remove.textContent = '×';
      remove.title = 'remove this knot';
      remove.addEventListener('click', () => { this.rows.splice(i, 1); this.render(); });
      cell(remove);
      this.tbody.append(tr);
    });
  }
}
