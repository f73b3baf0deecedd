// uPlot wrappers: one TracePlot per quantity, x = time in s, shared cursor, shared x zoom,
// event markers (vertical lines) and horizontal limit lines (saturation bounds).
import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';

export interface SeriesDef { col: string; label: string; color: string; dash?: number[]; width?: number }
export interface PlotDef {
  id: string;
  title: string;
  unit: string;          // shown on the axis, e.g. "mm"
  scale: number;         // display multiplier (1000 for m → mm)
  series: SeriesDef[];
  limits?: { value: number; label: string }[];
}
export interface Marker { t: number; kind: string; label: string }

export const COLORS = {
  reference: '#d62728',
  gap: '#1f63b4',
  measured: '#8fb4e3',
  estimate: '#e07b00',
  command: '#2a8c3c',
  state: '#6b3fa0',
  limit: '#b00020',
};
export const PALETTE = ['#1f63b4', '#d62728', '#2a8c3c', '#e07b00', '#6b3fa0', '#8c564b', '#d4a000', '#17becf'];

const MARK_COLOR: Record<string, string> = {
  changed: '#6b3fa0', contact: '#b00020', saturation: '#e07b00', started: '#555', paused: '#555', resumed: '#555', stopped: '#555',
};

function tickFmt(scale: number) {
  return (_u: uPlot, splits: number[]) => {
    const step = splits.length > 1 ? Math.abs(splits[1] - splits[0]) * scale : 0;
    const big = Math.max(...splits.map((v) => Math.abs(v * scale)));
    if (!(step > 0) || big >= 1e5 || (big < 1e-3 && big > 0)) return splits.map((v) => (v == null ? '' : trimNum(v * scale)));
    const dec = Math.max(0, Math.min(9, Math.ceil(-Math.log10(step) + 1e-9)));
    return splits.map((v) => (v == null ? '' : (v * scale).toFixed(dec)));
  };
}
function trimNum(v: number): string {
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(1);
  return Number(v.toPrecision(4)).toString();
}

/** y range with 8 % headroom; a flat trace gets a visible band instead of uPlot's default. */
export function yRange(min: number | null, max: number | null, scale: number): [number, number] {
  if (min == null || max == null || !Number.isFinite(min) || !Number.isFinite(max)) return [0, 1 / scale];
  if (max - min < 1e-12) {
    const d = Math.max(Math.abs(min) * 0.05, 1 / scale);
    return [min - d, max + d];
  }
  const pad = (max - min) * 0.08;
  return [min - pad, max + pad];
}

export class TracePlot {
  u: uPlot;
  def: PlotDef;
  markers: Marker[] = [];
  readonly root: HTMLElement;
  onZoom?: (min: number, max: number) => void;

  constructor(parent: HTMLElement, def: PlotDef, width: number, height: number, syncKey: string) {
    this.def = def;
    this.root = document.createElement('figure');
    this.root.className = 'plot';
    this.root.dataset.plot = def.id;
    const cap = document.createElement('figcaption');
    cap.textContent = `${def.title}${def.unit ? ` (${def.unit})` : ''}`;
    this.root.appendChild(cap);
    parent.appendChild(this.root);
    const scale = def.scale;
    const opts: uPlot.Options = {
      width,
      height,
      pxAlign: false,
      cursor: { sync: { key: syncKey }, drag: { x: true, y: false, setScale: false } },
      select: { show: true, left: 0, top: 0, width: 0, height: 0 },
      legend: { live: true },
      scales: { x: { time: false }, y: { range: (_u, min, max) => yRange(min, max, scale) } },
      axes: [
        { label: 'time (s)', labelSize: 18, size: 36, values: tickFmt(1), grid: { stroke: '#e4e7ec' }, ticks: { stroke: '#c9ced6' } },
        { label: def.unit, labelSize: 18, size: 56, values: tickFmt(scale), grid: { stroke: '#e4e7ec' }, ticks: { stroke: '#c9ced6' } },
      ],
      series: [
        { label: 't (s)', value: (_u, v) => (v == null ? '—' : v.toFixed(3)) },
        ...def.series.map((s) => ({
          label: s.label,
          stroke: s.color,
          width: s.width ?? 1.5,
          dash: s.dash,
          points: { show: false },
          value: (_u: uPlot, v: number | null) => (v == null ? '—' : trimNum(v * scale)),
        })),
      ],
      hooks: {
        draw: [(u) => this.drawOverlays(u)],
        setSelect: [
          (u) => {
            if (u.select.width < 4) return;
            const min = u.posToVal(u.select.left, 'x');
            const max = u.posToVal(u.select.left + u.select.width, 'x');
            u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
            this.onZoom?.(min, max);
          },
        ],
      },
    };
    const empty: uPlot.AlignedData = [new Float64Array(0), ...def.series.map(() => new Float64Array(0))];
    this.u = new uPlot(opts, empty, this.root);
  }

  setData(data: uPlot.AlignedData, xmin: number, xmax: number) {
    this.u.batch(() => {
      this.u.setData(data, false);
      this.u.setScale('x', { min: xmin, max: xmax });
    });
  }

  setSize(width: number, height: number) {
    this.u.setSize({ width, height });
  }

  private drawOverlays(u: uPlot) {
    const ctx = u.ctx;
    const { left, top, width, height } = u.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, height);
    ctx.clip();
    const dpr = devicePixelRatio || 1;
    ctx.font = `${11 * dpr}px system-ui, sans-serif`;
    for (const lim of this.def.limits ?? []) {
      const y = u.valToPos(lim.value, 'y', true);
      if (!Number.isFinite(y)) continue;
      ctx.strokeStyle = COLORS.limit;
      ctx.setLineDash([6 * dpr, 4 * dpr]);
      ctx.lineWidth = 1 * dpr;
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.textAlign = 'right';
      const ty = y + (y < top + 16 * dpr ? 13 * dpr : -4 * dpr);
      const tw = ctx.measureText(lim.label).width;
      ctx.fillStyle = 'rgba(255,255,255,0.85)';
      ctx.fillRect(left + width - tw - 8 * dpr, ty - 11 * dpr, tw + 6 * dpr, 14 * dpr);
      ctx.fillStyle = COLORS.limit;
      ctx.fillText(lim.label, left + width - 5 * dpr, ty);
      ctx.textAlign = 'left';
    }
    const xmin = u.scales.x.min ?? 0;
    const xmax = u.scales.x.max ?? 0;
    let lastLabelX = -1e9;
    for (const m of this.markers) {
      if (m.t < xmin || m.t > xmax) continue;
      const x = u.valToPos(m.t, 'x', true);
      ctx.strokeStyle = MARK_COLOR[m.kind] ?? '#555';
      ctx.setLineDash(m.kind === 'changed' ? [] : [3 * dpr, 3 * dpr]);
      ctx.lineWidth = (m.kind === 'changed' ? 2 : 1) * dpr;
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + height);
      ctx.stroke();
      if (x - lastLabelX > 60 * dpr) {
        ctx.fillStyle = MARK_COLOR[m.kind] ?? '#555';
        ctx.fillText(m.label, x + 3 * dpr, top + 12 * dpr);
        lastLabelX = x;
      }
    }
    ctx.restore();
  }
}

/** The plots of a run, from its trace columns: gap, command, then each other true state with its estimate. */
export function plotDefs(columns: string[], inputUnit: string, outMin?: number, outMax?: number): PlotDef[] {
  const has = (c: string) => columns.includes(c);
  const defs: PlotDef[] = [];
  const gap: SeriesDef[] = [];
  if (has('reference_m')) gap.push({ col: 'reference_m', label: 'reference', color: COLORS.reference, dash: [6, 3], width: 2 });
  if (has('measured_gap_m')) gap.push({ col: 'measured_gap_m', label: 'measured gap', color: COLORS.measured, width: 1 });
  if (has('gap_m')) gap.push({ col: 'gap_m', label: 'gap (true)', color: COLORS.gap, width: 2 });
  if (has('gap_estimate_m')) gap.push({ col: 'gap_estimate_m', label: 'gap estimate', color: COLORS.estimate, dash: [4, 2] });
  defs.push({ id: 'gap', title: 'Gap and reference', unit: 'mm', scale: 1e3, series: gap });
  const limits: { value: number; label: string }[] = [];
  if (outMin !== undefined && Number.isFinite(outMin)) limits.push({ value: outMin, label: `output_min ${trimNum(outMin)}` });
  if (outMax !== undefined && Number.isFinite(outMax)) limits.push({ value: outMax, label: `output_max ${trimNum(outMax)}` });
  defs.push({ id: 'command', title: 'Command', unit: inputUnit, scale: 1, series: [{ col: 'command', label: 'command u', color: COLORS.command, width: 1.5 }], limits });
  if (has('coil_current_A')) {
    const s: SeriesDef[] = [{ col: 'coil_current_A', label: 'coil current (true)', color: COLORS.state, width: 2 }];
    if (has('current_estimate_A')) s.push({ col: 'current_estimate_A', label: 'current estimate', color: COLORS.estimate, dash: [4, 2] });
    defs.push({ id: 'current', title: 'Coil current', unit: 'A', scale: 1, series: s });
  }
  if (has('velocity_m_per_s')) {
    const s: SeriesDef[] = [{ col: 'velocity_m_per_s', label: 'velocity (true)', color: COLORS.state, width: 2 }];
    if (has('velocity_estimate_m_per_s')) s.push({ col: 'velocity_estimate_m_per_s', label: 'velocity estimate', color: COLORS.estimate, dash: [4, 2] });
    defs.push({ id: 'velocity', title: 'Velocity', unit: 'mm/s', scale: 1e3, series: s });
  }
  return defs;
}
